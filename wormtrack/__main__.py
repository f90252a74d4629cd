import sys

from wormtrack.cli import main

sys.exit(main())
