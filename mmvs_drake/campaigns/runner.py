"""Running a campaign on ``dask.distributed``: each sampled case with each controller.

A :class:`CampaignSpec` names a scenario, the number of runs, the ``--vary`` keys, the
controllers and the campaign seed. :func:`campaign_tasks` turns it into one
:class:`RunTask` per (controller, case): the run as a
:class:`~mmvs_drake.experiments.run.RunSpec`, whose ``mmvs run`` arguments replay it
alone (:meth:`RunTask.replay_command`). The workers run :func:`execute_run`, which
loads the scenario of that spec, simulates it, scores it and judges it by the fault
catalogue's pass rule (:func:`mmvs_drake.experiments.faults.judge`); a run that raises
is a row with its error.

:func:`run_campaign` sends the tasks to a Dask cluster (a ``LocalCluster`` on 127.0.0.1
with one worker process per core, an existing scheduler by its address, over TLS for a
``tls://`` one, or a given ``Client``: :mod:`mmvs_drake.campaigns.cluster`), keeps a
bounded number in flight, and writes the rows to the table as they come
(:mod:`mmvs_drake.campaigns.table`): no signals reach the client, and a rerun skips the
runs the table has.

The pass rule's final-error bound is the catalogue's (``bound_px``, 4 px for
Experiment II) plus :data:`NOISE_PEAK_FACTOR` px per px of camera noise std above the
scenario's own (docs/paper.md#noise-allowance).
"""

from __future__ import annotations

import contextlib
import gc
import json
import os
import shlex
import socket
import sys
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from mmvs_drake.campaigns import table
from mmvs_drake.campaigns.cluster import campaign_client
from mmvs_drake.campaigns.sampler import parse_vary, sample_cases, set_text
from mmvs_drake.control.registry import split_choice, variant_layer
from mmvs_drake.experiments.run import RunSpec

#: Final-error allowance (px) per px of camera noise std above the scenario's own.
NOISE_PEAK_FACTOR = 3.5
#: Column prefix of the sampled values (``vary:q0[2]``).
VARY_PREFIX = "vary:"
SPEC_FILE = "campaign.json"
HISTORY_FILE = "history.jsonl"
#: Arguments a rerun may change and still resume the campaign.
_RESUMABLE = ("runs", "controllers", "save_signals")
#: Rows gathered on the client before they are written as one part file.
ROWS_PER_PART = 8


@dataclass
class CampaignSpec:
    """What a campaign runs (``mmvs sweep``'s arguments).

    Attributes
    ----------
    scenario : shipped scenario name or YAML path.
    runs : number of sampled cases; each is run once per controller.
    vary : ``KEY=DIST`` texts (:mod:`mmvs_drake.campaigns.sampler`).
    controllers : registry names (``mmvs list``), run on the same cases.
    seed : the campaign seed, from which each run's seed and values are drawn.
    sets : ``--set`` overrides applied to every run, before the sampled values.
    plant, camera, duration_s, robot : as ``mmvs run --plant/--camera/--duration/--robot``
        (None: the scenario's).
    bound_px : the pass rule's final-error bound before the noise allowance (None: the
        fault catalogue's ``bound_px``).
    save_signals : also save each run's signals (``DIR/signals/…npz``).
    """

    scenario: str
    runs: int
    vary: list[str] = field(default_factory=list)
    controllers: list[str] = field(default_factory=lambda: ["paper+adaptive"])
    seed: int = 0
    sets: list[str] = field(default_factory=list)
    plant: str | None = None
    robot: str | None = None
    camera: str | None = None
    duration_s: float | None = None
    bound_px: float | None = None
    save_signals: bool = False

    def validate(self) -> None:
        """Raises ``ValueError`` naming the bad argument (a vary, a controller, a --set)."""
        varies = dict(parse_vary(text) for text in self.vary)
        if len(varies) != len(self.vary):
            raise ValueError(f"--vary: a key is given twice in {self.vary}")
        if not self.controllers:
            raise ValueError("--controllers: at least one controller")
        for name in self.controllers:
            try:
                variant_layer(*split_choice(name))  # the controller and its variant exist
            except ValueError as err:
                raise ValueError(f"--controllers: {err}") from None
        if len(set(self.controllers)) != len(self.controllers):
            raise ValueError(f"--controllers: a controller is given twice in {self.controllers}")
        sample_cases(varies, self.runs, self.seed)
        if self.bound_px is not None and not self.bound_px > 0:
            raise ValueError(f"--bound-px must be > 0, got {self.bound_px!r}")

    def key(self) -> dict:
        """What must match for a rerun to resume a campaign: all but ``runs``,
        ``controllers`` and ``save_signals`` (a case depends on the seed, its index and the
        keys only, so a rerun may add runs or controllers)."""
        return {k: v for k, v in asdict(self).items() if k not in _RESUMABLE}


@dataclass
class RunTask:
    """One run of a campaign: its identity, its sampled values and its :class:`RunSpec`."""

    controller: str
    index: int
    seed: int
    values: dict
    spec: RunSpec
    bound_px: float
    noise_reference_px: float
    signals_path: str | None = None

    def replay_command(self) -> str:
        """The shell command that replays this run alone (``mmvs run …``)."""
        return shlex.join(["mmvs", *self.spec.args()])

    def identity(self) -> dict:
        row = {"controller": self.controller, "index": self.index, "seed": self.seed}
        row.update({f"{VARY_PREFIX}{k}": v for k, v in self.values.items()})
        return row


def run_spec(spec: CampaignSpec, controller: str, seed: int, values: dict) -> RunSpec:
    """One run of the campaign: the spec's scenario, options and ``--set``, the controller,
    the seed, and the sampled values as ``--set`` (after the spec's own)."""
    return RunSpec(
        scenario=spec.scenario,
        overrides=[*spec.sets, *(set_text(k, v) for k, v in values.items())],
        robot=spec.robot,
        controller=controller,
        plant=spec.plant,
        camera=spec.camera,
        duration_s=None if spec.duration_s is None else float(spec.duration_s),
        seed=seed,
    )


def base_scenario(spec: CampaignSpec):
    """The scenario of the spec before sampling (its ``--set``, plant, camera, duration)."""
    return run_spec(spec, spec.controllers[0], 0, {}).load()


def check_vary_keys(scenario, keys: list[str]) -> None:
    """Refuses a ``--vary`` key that is not a field of ``scenario`` or an index out of its
    list, before any run (a sampled value is checked by its run)."""
    from mmvs_drake.scenarios.scenario import override_yaml, scenario_value, split_index

    for key in keys:
        name, index = split_index(key)
        try:
            scenario_value(scenario, name)
        except ValueError:
            raise ValueError(f"--vary {key}: {name} is not a field of the scenario") from None
        if index is not None:
            try:
                override_yaml(f"{key}=0", scenario)
            except ValueError as err:
                raise ValueError(f"--vary {key}: {str(err).split(': ', 1)[1]}") from None


def default_bound_px() -> float:
    """The fault catalogue's final-error bound (px)."""
    from mmvs_drake.experiments.faults import load_catalogue

    return float(load_catalogue().bound_px)


def campaign_tasks(spec: CampaignSpec, out_dir: Path | None = None) -> list[RunTask]:
    """Every run of the campaign, case by case, each with every controller.

    Raises
    ------
    ValueError
        A bad argument of the spec, or a base scenario that does not load.
    """
    spec.validate()
    base = base_scenario(spec)
    check_vary_keys(base, [parse_vary(text)[0] for text in spec.vary])
    noise0 = float(base.camera.noise_std_px)
    bound = default_bound_px() if spec.bound_px is None else float(spec.bound_px)
    varies = dict(parse_vary(text) for text in spec.vary)
    tasks = []
    for case in sample_cases(varies, spec.runs, spec.seed):  # case by case: a campaign
        for controller in spec.controllers:  # stopped early has each controller's first cases
            signals = None
            if spec.save_signals and out_dir is not None:
                signals = str(Path(out_dir) / "signals" / controller / f"{case.index:05d}.npz")
            run = run_spec(spec, controller, case.seed, case.values)
            tasks.append(
                RunTask(
                    controller, case.index, case.seed, case.values, run, bound, noise0, signals
                )
            )
    return tasks


def _metric_columns(metrics: dict) -> dict:
    """The run's metrics as columns: all of ``metrics.json`` but the run's identity, and the
    forward channel's chatter as numbers (``chatter_v_ref_u`` …, docs/paper.md#chatter-metric)."""
    skip = ("scenario", "seed", "controller", "chi_reference", "target_mast_height_m")
    row = {k: v for k, v in metrics.items() if k not in skip}
    row["sim_wall_time_s"] = row.pop("wall_time_s")
    for name in ("chatter_v_c", "chatter_v_ref", "chatter_v", "v_ref_rate_at_limit_fraction"):
        values = metrics.get(name)
        row[f"{name}_u"] = None if values is None else values[0]
    return row


def _judge(result, task: RunTask) -> dict:
    """The fault catalogue's pass rule, with the noise allowance of the module docstring."""
    from mmvs_drake.experiments.faults import FaultCase, judge

    scenario = result.experiment.scenario
    noise = float(scenario.camera.noise_std_px)
    bound = task.bound_px + NOISE_PEAK_FACTOR * max(0.0, noise - task.noise_reference_px)
    case = FaultCase(name="campaign", level="severe", bound_px=bound)
    row = judge(result.signals, scenario, case, bound)
    return {("judged_final_error_px" if k == "final_error_px" else k): v for k, v in row.items()}


def execute_run(task: RunTask) -> dict:
    """Runs one task (on a worker): its table row. Never raises: an error is in the row."""
    from mmvs_drake.experiments.run import run_scenario

    row = {**task.identity(), "completed": False, "passed": False, "error": None}
    start = time.perf_counter()
    try:
        scenario = task.spec.load()
        result = run_scenario(scenario, None, figures=False, replay=False)
        row.update(_metric_columns(result.metrics))
        row.update(_judge(result, task))
        row["completed"] = True
        if task.signals_path is not None:
            Path(task.signals_path).parent.mkdir(parents=True, exist_ok=True)
            np.savez_compressed(task.signals_path, **result.signals)
        del result
    except Exception as err:  # any error: the campaign goes on, the row says why
        row["error"] = traceback.format_exception_only(type(err), err)[-1].strip()
        row["passed"] = False
    # The run's Drake objects are freed here, in this thread: a collection in another
    # thread (the worker's event loop) may abort the process.
    gc.collect()
    row["wall_time_s"] = time.perf_counter() - start
    row["worker"] = socket.gethostname() + f":{os.getpid()}"
    row["replay_command"] = task.replay_command()
    return row


def _failed_row(task: RunTask, err: BaseException) -> dict:
    """The row of a task whose worker died (a ``KilledWorker``) or could not run it."""
    text = traceback.format_exception_only(type(err), err)[-1].strip()
    return {
        **task.identity(),
        "completed": False,
        "passed": False,
        "error": text,
        "replay_command": task.replay_command(),
    }


def prepare_out_dir(spec: CampaignSpec, out_dir: str | Path) -> Path:
    """Creates ``out_dir`` with ``campaign.json``, or checks that the campaign it holds is
    this one (:meth:`CampaignSpec.key` the same) to resume it.

    Raises
    ------
    ValueError
        ``out_dir`` is a file, holds another campaign (naming the arguments that differ),
        or holds files of its own without ``campaign.json``.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: is a file, not a folder")
    path = out / SPEC_FILE
    if path.is_file():
        old = json.loads(path.read_text())
        new = json.loads(json.dumps(asdict(spec)))
        keys = (set(old) | set(new)) - set(_RESUMABLE)
        differ = sorted(k for k in keys if old.get(k) != new.get(k))
        if differ:
            shown = "; ".join(f"{k}: {old.get(k)!r} there, {new.get(k)!r} now" for k in differ)
            raise ValueError(
                f"--out {out}: holds another campaign ({shown}); resume it with the same "
                "arguments or choose another folder"
            )
    elif out.exists() and any(out.iterdir()):
        raise ValueError(f"--out {out}: the folder holds files but no {SPEC_FILE}; choose another")
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(asdict(spec), indent=2) + "\n")
    return out


@dataclass
class CampaignResult:
    """What :func:`run_campaign` did: the table's folder, how many runs it ran this time and
    how many it found done, and the wall time (s) of this call."""

    out_dir: Path
    ran: int
    skipped: int
    wall_time_s: float


def _progress(total: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(
        total=total, unit="run", disable=None if enabled else True, file=sys.stderr, smoothing=0.1
    )


def _send(client, tasks: list[RunTask], out: Path, progress: bool, written: list) -> None:
    """Runs ``tasks`` on ``client``, a bounded number in flight, writing rows as they come
    (``written`` gets each batch's number of rows, also when interrupted)."""
    from dask.distributed import as_completed

    threads = sum(client.nthreads().values()) or 1
    in_flight = max(2, 2 * threads)
    pending = iter(tasks)
    futures = {}

    def submit_next(queue) -> None:
        task = next(pending, None)
        if task is not None:
            future = client.submit(
                execute_run,
                task,
                pure=False,
                key=f"run-{task.controller}-{task.index}-{time.time_ns()}",
            )
            futures[future.key] = task
            queue.add(future)

    queue = as_completed([])
    for _ in range(in_flight):
        submit_next(queue)
    rows: list[dict] = []
    try:
        with _progress(len(tasks), progress) as bar:
            for future in queue:
                task = futures.pop(future.key)
                try:
                    rows.append(future.result())
                except Exception as err:  # the worker died: the row says so
                    rows.append(_failed_row(task, err))
                future.release()
                bar.update(1)
                if len(rows) >= ROWS_PER_PART:
                    table.write_part(rows, out)
                    written.append(len(rows))
                    rows = []
                submit_next(queue)
    finally:
        table.write_part(rows, out)  # also when interrupted: keep what finished
        written.append(len(rows))


def run_campaign(
    spec: CampaignSpec,
    out_dir: str | Path,
    client=None,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = False,
    security=None,
    dashboard: bool = False,
) -> CampaignResult:
    """Runs the campaign ``spec`` into ``out_dir`` (``runs.parquet``), skipping the runs
    the folder's table has (resume). From Python or a notebook::

        from mmvs_drake.campaigns.runner import CampaignSpec, run_campaign
        spec = CampaignSpec("experiment2", runs=20, vary=["target.speed_mps=uniform(0.05,0.4)"])
        run_campaign(spec, "results/sweep", progress=True)

    Parameters
    ----------
    client : a ``dask.distributed.Client`` to use (else one is made, and closed after).
    scheduler : the address of an existing scheduler (when no ``client``).
    workers : the number of worker processes of the ``LocalCluster`` (default: cores).
    progress : show a progress bar on stderr.
    security : a ``distributed.security.Security`` for ``scheduler`` (a ``tls://`` one;
        :func:`mmvs_drake.campaigns.cluster.scheduler_security`).
    dashboard : the local cluster serves Dask's dashboard on 127.0.0.1 (its URL printed).
    """
    start = time.perf_counter()
    campaign_tasks(spec)  # a bad argument is refused before the folder is made
    out = prepare_out_dir(spec, out_dir)
    tasks = campaign_tasks(spec, out)
    done = table.done_run_ids(out)
    todo = [t for t in tasks if (t.controller, t.index) not in done]
    threads, written = 0, []
    try:
        if todo:
            with contextlib.ExitStack() as stack:
                if client is None:
                    client = stack.enter_context(
                        campaign_client(scheduler, workers, security, dashboard)
                    )
                threads = sum(client.nthreads().values())
                _send(client, todo, out, progress, written)
    finally:  # an interrupted call is logged too, with the runs it wrote
        wall = time.perf_counter() - start
        result = CampaignResult(out, sum(written), len(tasks) - len(todo), wall)
        _log_call(out, result, threads, interrupted=sum(written) < len(todo))
    table.consolidate(out)
    return result


def _log_call(out: Path, result: CampaignResult, threads: int, interrupted: bool) -> None:
    """One line of ``history.jsonl``: when, how long, how many runs, on how many threads."""
    entry = {
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "wall_time_s": result.wall_time_s,
        "ran": result.ran,
        "skipped": result.skipped,
        "threads": threads,
        "interrupted": interrupted,
    }
    with open(out / HISTORY_FILE, "a") as f:
        f.write(json.dumps(entry) + "\n")
