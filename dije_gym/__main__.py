import sys

from dije_gym.baselines.cli import main

sys.exit(main())
