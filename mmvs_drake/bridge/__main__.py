"""``python -m mmvs_drake.bridge station|control|replay …`` (see :func:`command.main`)."""

import sys

from mmvs_drake.bridge.command import main

sys.exit(main())
