"""Load a dataset that `export lerobot` wrote with lerobot's own LeRobotDataset, offline, and
check it against the files read with pyarrow and PyAV (tests/app/runs/lerobot_reading.py).
Not part of make test (lerobot needs torch): run it where lerobot 0.4.x is installed,

    python tests/app/runs/load_with_lerobot.py DATASET_DIR

from this folder (it imports tests.app.runs.lerobot_reading; pyarrow and av come with lerobot).
"""

import os
import sys
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")        # from its folder only, never the Hub
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[3]))


def main(root: str) -> int:
    import lerobot
    import numpy as np
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from tests.app.runs.lerobot_reading import read_dataset

    ds = LeRobotDataset("shapeservo/export", root=root, video_backend="pyav")
    files = read_dataset(Path(root))
    assert len(ds) == len(files.data["index"]) and ds.num_episodes == len(files.episodes)
    import av

    video = Path(root) / "videos/observation.images.color/chunk-000/file-000.mp4"
    with av.open(str(video)) as container:    # every 10th frame at full size, by PyAV itself
        sampled = {k: f.to_ndarray(format="rgb24")
                   for k, f in enumerate(container.decode(video=0)) if k % 10 == 0}
    worst = 0.0
    for i in range(len(ds)):
        item = ds[i]
        np.testing.assert_array_equal(item["observation.state"].numpy(),
                                      files.data["observation.state"][i])
        np.testing.assert_array_equal(item["action"].numpy(), files.data["action"][i])
        assert item["task"] == files.tasks[int(files.data["task_index"][i])]
        if i in sampled:
            image = item["observation.images.color"].numpy().transpose(1, 2, 0) * 255
            worst = max(worst, float(np.abs(image - sampled[i]).mean()))
    print(f"lerobot {lerobot.__version__}: {ds.num_episodes} episodes, {len(ds)} frames at "
          f"{ds.fps} Hz, tasks {list(ds.meta.tasks.index)}; states, actions and tasks equal "
          f"the files'; every 10th frame within {worst:.2f} of 255 of PyAV's (mean)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
