import sys

from gaitcast_sim.cli import main

sys.exit(main())
