import sys

from quadformation.cli import main

sys.exit(main())
