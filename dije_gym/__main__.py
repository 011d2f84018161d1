import sys

from dije_gym.cli import main

sys.exit(main())
