"""`python -m wmr_drive.cli`: the same as the `wmr-drive` command."""

import sys

from wmr_drive.cli.main import main

sys.exit(main())
