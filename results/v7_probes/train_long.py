"""The probe's training: one v6 leg's recipe exactly (its saved model and training
configs, the same data and split), with only the step count (and the snapshot spacing)
changed, on one thread as the experiment's parallel legs train.

Usage: python results/v7_probes/train_long.py <task>/<inputs>/seed<N> <steps> <out> [<data>]
(reads runs/table1_cpu_v6/runs/<leg>/config.json; resumes <out> if it holds a run).
<data>: another folder of demonstrations in place of v6's (the second probe's, recorded
without planted misses from the same seeds; README.md).
"""

import dataclasses
import json
import sys
from pathlib import Path

import torch

from gelloforce.learning.act.config import ACTConfig
from gelloforce.learning.train import train
from gelloforce.learning.train_config import TrainConfig

V6 = Path("runs/table1_cpu_v6")


def main(leg: str, steps: int, out: str, data: str | None = None) -> None:
    torch.set_num_threads(1)
    saved = json.loads((V6 / "runs" / leg / "config.json").read_text())
    model = ACTConfig(
        **{k: tuple(v) if isinstance(v, list) else v for k, v in saved["model"].items()}
    )
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    fields = {k: v for k, v in saved["train"].items() if k in names}
    # The v6 runner lived in another worktree whose runs/ linked to this one's.
    fields["data_dir"] = data or str(V6 / "data" / leg.split("/")[0])
    fields.update(steps=steps, out_dir=out, snapshot_every_steps=3000, progress_bar=False)
    result = train(
        TrainConfig(**fields), model, resume=(Path(out) / "checkpoint_last.pt").is_file()
    )
    print(f"{result.run_dir}: step {result.step}")


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3], *sys.argv[4:5])
