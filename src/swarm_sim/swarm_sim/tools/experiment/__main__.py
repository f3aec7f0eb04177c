"""``python -m swarm_sim.tools.experiment``: the same as ``ros2 run swarm_sim experiment``."""

import sys

from swarm_sim.tools.experiment.cli import main


sys.exit(main())
