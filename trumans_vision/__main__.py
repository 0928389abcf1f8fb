import sys

from trumans_vision.cli import main

sys.exit(main())
