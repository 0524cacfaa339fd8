"""`python -m swarm_cli ...`: the `swarm` command, as the launcher starts every agent."""

import sys

from swarm_cli.main import main

sys.exit(main())
