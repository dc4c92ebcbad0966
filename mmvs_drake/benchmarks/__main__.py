"""``python -m mmvs_drake.benchmarks`` (``make bench``): every benchmark of the toolkit.

Prints, in turn, the speed of the robot plants, the time per geometric and
per rendered camera frame, and Experiment II's speed and peak memory for each
plant and camera. Each module can also be run on its own with its options.
"""

import sys

from mmvs_drake.benchmarks import experiments, plants, vision_geometric, vision_rendered


def main() -> int:
    for title, module in (
        ("robot plants (40 s drive)", plants),
        ("geometric camera", vision_geometric),
        ("rendered camera", vision_rendered),
        ("Experiment II", experiments),
    ):
        print(f"\n=== {title} ===")
        sys.stdout.flush()
        module.main([])
    return 0


if __name__ == "__main__":
    sys.exit(main())
