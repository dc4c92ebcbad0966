"""Every command of the README and the docs runs as written (issue 21, finding 3).

The commands are the ``mmvs …`` and ``python examples/…`` lines of the ```sh and
```console blocks of README.md and docs/*.md (a line ending in ``\\`` goes on, ``# …``
is a comment, a console's ``$ `` prompt is dropped). :data:`COMMANDS` classifies each:

- ``RUN``: run by the fast suite, in-process through ``mmvs``'s ``main()`` (no Python
  start-up per command), and its outputs checked against the command;
- ``LONG``: run the same way by ``make test-all`` only (``@pytest.mark.long``): the
  rendered camera, the Dask campaigns, identification, the costlier repeats;
- ``PARSE``: never run, for the reason beside it (a server, a cluster, the shipped χ
  file replaced, or a command whose length is its point).

Every command, whatever its class, is parse-checked by the fast suite
(:func:`check_command`): the CLI's own argparse parser, then what the command loads
before it runs (the scenario with each controller, the fault catalogue's cases, the
campaign's cases, the robot, the benchmark's options). A docs command that
:data:`COMMANDS` does not list, or an entry that no doc has any more, fails
:func:`test_every_docs_command_is_classified`: a new command cannot escape.

A command runs as written, in a fresh folder (its ``results/`` and ``--out`` land there),
but for these rewritings, all for speed (:func:`fast_argv`):

- ``mmvs run``, ``mmvs compare``: ``--duration 0.5`` (given or replacing the docs' value);
- ``mmvs sweep``: ``--runs 2 --duration 0.5 --workers 1``;
- ``mmvs identify``: ``--duration 8 --validation-duration 4``;

(``mmvs faults`` runs as written: its cases are 20 s; its exit status 1, a case failed, is
its verdict, checked against the docs'), and for these stand-ins of what the docs leave to
the reader (:func:`reader_folder`):

- ``my_module:MyController``, the reader's own controller: a ``my_module.py`` whose
  ``MyController`` is ``examples/proportional_controller.py``'s;
- ``proportional_controller:…``: the example copied into the folder, which is on the path
  (docs/controllers.md copies it to ``~/work`` and sets ``PYTHONPATH=$PWD``);
- ``my_scenario.yaml``: the README's file of that name (its ```yaml block).
"""

import contextlib
import dataclasses
import io
import json
import re
import runpy
import shlex
import shutil
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

from mmvs_drake.experiments.cli import main, make_parser

REPO = Path(__file__).resolve().parents[1]
DOCS = (REPO / "README.md", *sorted((REPO / "docs").glob("*.md")))
EXAMPLE = REPO / "examples" / "proportional_controller.py"

RUN, LONG, PARSE = "run", "long", "parse"

#: Every command of the docs (as written, its comment dropped) and how it is checked: RUN,
#: LONG, or (PARSE, why it is never run).
COMMANDS = {
    # README.md: the mmvs command
    "mmvs run experiment2": RUN,
    "mmvs run experiment2 --camera rendered": LONG,
    "mmvs run experiment2 --camera rendered --video-fps 5": LONG,
    "mmvs run experiment1 --plant reduced --seed 3": RUN,
    "mmvs run experiment2 --controller paper+none": LONG,
    "mmvs run experiment2 --controller ibvs": LONG,
    "mmvs run experiment2 --controller my_module:MyController": LONG,
    'mmvs run experiment2 --set "q0[2]=0.2"': LONG,
    "mmvs run experiment2 --set controller.kinematic.use_obstacle_avoidance=false": LONG,
    "mmvs run my_scenario.yaml --duration 20 --out results/mine": RUN,
    "mmvs compare experiment2 --set target.speed_mps=0.3": RUN,
    "mmvs compare experiment2 --controllers paper,ibvs": LONG,
    "mmvs diagram experiment2 --out diagrams/experiment2.svg": RUN,
    "mmvs list": RUN,
    "mmvs identify": LONG,
    "mmvs identify --write-model": (PARSE, "it replaces the shipped χ file of the robot"),
    "mmvs run experiment2 --robot husky_ur5e": RUN,
    "mmvs identify --robot husky_ur5e": LONG,
    "mmvs bench": (PARSE, "the benchmarks: minutes of timing runs, which are their point"),
    "mmvs bench plants --duration 20": (PARSE, "a benchmark: its timing runs are its point"),
    'mmvs sweep experiment2 --runs 200 --vary "target.speed_mps=uniform(0.05,0.4)" '
    "--out results/speeds": LONG,
    "mmvs report results/speeds": LONG,
    # README.md: safety under faults, campaigns
    "mmvs faults": (PARSE, "the whole catalogue, 27 runs: tests/test_fault_catalogue.py"),
    "mmvs faults --only noise-severe --out results/noise": LONG,
    "mmvs sweep experiment2 --runs 200 --plant reduced --seed 1 "
    '--vary "camera.noise_std_px=uniform(0,2)" '
    '--vary "controller.initial_chi_error=uniform(-0.5,0.5)" '
    '--vary "target.speed_mps=uniform(0.05,0.4)" --vary "q0[2]=uniform(-0.3,0.3)" '
    "--controllers paper+adaptive,no_feedforward+adaptive,ibvs+adaptive "
    "--out results/sweep": LONG,
    "mmvs report results/sweep": LONG,
    # docs/campaigns.md
    "mmvs sweep experiment2 --runs 1000 --plant reduced "
    '--vary "target.speed_mps=uniform(0.05,0.4)" --out /shared/sweep '
    "--scheduler tls://HOST:8786 --tls-ca-file ca.pem --tls-cert client.pem "
    "--tls-key client-key.pem": (PARSE, "it needs the reader's Dask cluster and certificates"),
    # docs/controllers.md
    "mmvs run experiment2 --controller ibvs+fixed": LONG,
    "mmvs run experiment2 --controller paper --set controller.adaptive.mode=none": LONG,
    "mmvs compare experiment2 --controllers paper,ibvs,my_module:MyController": RUN,
    "mmvs sweep experiment2 --runs 20 --controllers paper+adaptive,my_module:MyController "
    '--vary "target.speed_mps=uniform(0.05,0.4)" --out results/mine_sweep': LONG,
    "mmvs faults --controller my_module:MyController --only nominal": LONG,
    "mmvs run experiment2 --controller proportional_controller:ProportionalController "
    "--duration 20": RUN,
    "mmvs run experiment2 --controller proportional_controller:ProportionalController "
    "--set controller.gain=0.4 --plant reduced": LONG,
    "mmvs faults --controller proportional_controller:ProportionalController --only nominal": RUN,
    "mmvs sweep experiment2 --runs 4 --plant reduced --duration 10 "
    "--controllers proportional_controller:ProportionalController "
    '--vary "target.speed_mps=uniform(0.05,0.2)" --out sweep': LONG,
    # docs/faults.md
    "mmvs run experiment2 --set camera.drop_probability=0.05 --set camera.drop_burst_frames=5 "
    '--set "camera.marker_loss=[{marker: 2, start_s: 8.0, end_s: 9.0}]" '
    "--set camera.model.occlusion=true "
    '--set "robot_faults.payload={body: camera_link, mass_kg: 0.4, time_s: 10.0}"': RUN,
    'mmvs run experiment2 --duration 12 --set "robot_faults.outage.camera={start_s: 8.0, '
    'mode: freeze}"': RUN,
    # docs/vision.md
    "mmvs run experiment2 --set target.markers=apriltag --camera rendered": LONG,
    "mmvs run real_vision --camera rendered": LONG,
    "mmvs run real_vision --controller pbvs": RUN,
    "mmvs run real_vision --set camera.undistort=false": LONG,
    "mmvs bench flips": (PARSE, "a benchmark: its table of poses is its point"),
    "mmvs bench vision_rendered --backend EGL --markers apriltag --calibration webcam_640x480": (
        PARSE,
        "a benchmark: its frame timings are its point",
    ),
    "mmvs sweep real_vision --runs 8 --plant reduced --seed 1 "
    '--vary "camera.noise_std_px=[0.5,0.5,1.0,1.0]" '
    '--vary "camera.calibration=[webcam_640x480,barrel_640x480]" '
    '--vary "q0[2]=uniform(-0.2,0.2)" '
    "--controllers paper+adaptive,ibvs+adaptive,pbvs --workers 1 --out results/real_vision": LONG,
    # README.md and docs/bridge.md: the bridge
    "mmvs station experiment2": (PARSE, "a server that runs until stopped: test_bridge_processes"),
    "mmvs control experiment2 --controller ibvs": (PARSE, "a node that waits for a station"),
    "mmvs station experiment2 --out results/station --record results/station.mcap": (
        PARSE,
        "a server that runs until stopped: test_bridge_processes",
    ),
    "mmvs control experiment2 --out results/control": (PARSE, "a node that waits for a station"),
    "mmvs control experiment2 --controller ibvs+fixed": (PARSE, "a node that waits for a station"),
    "mmvs run experiment2 --record results/e2.mcap": RUN,
    "mmvs replay results/e2.mcap --controller ibvs": (
        PARSE,
        "it reads the recording of the command before it: tests/test_replay.py",
    ),
    "mmvs replay results/e2.mcap --out results/e2_replay.mcap": (
        PARSE,
        "it reads the recording of the command before it: tests/test_replay.py",
    ),
    "mmvs station experiment2 --remote --listen tls/0.0.0.0:7448 --tls-ca-file ca.pem "
    "--tls-cert station.pem --tls-key station-key.pem": (
        PARSE,
        "it listens on the network, with the reader's certificates",
    ),
    "mmvs control experiment2 --remote --connect tls/robot.example.org:7448 "
    "--tls-ca-file ca.pem --tls-cert control.pem --tls-key control-key.pem": (
        PARSE,
        "it needs the reader's robot and certificates",
    ),
    # docs/paper.md
    "mmvs bench noise": (PARSE, "24 runs of 60 s: the trade-off table is its point"),
}

#: The rewritings for speed, by subcommand: (option, value) set on the command.
FAST_OPTIONS = {
    "run": (("--duration", "0.5"),),
    "compare": (("--duration", "0.5"),),
    "sweep": (("--runs", "2"), ("--duration", "0.5"), ("--workers", "1")),
    "identify": (("--duration", "8"), ("--validation-duration", "4")),
}


# ------------------------------------------------------------------------------------------
# The commands of the docs
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DocCommand:
    """A command of a doc: its text (comment dropped, spaces collapsed) and where it is."""

    text: str
    where: str

    @property
    def words(self) -> list[str]:
        return shlex.split(self.text)


_FENCE = re.compile(r"^\s*```\s*(\S*)")
_COMMENT = re.compile(r"\s+#\s.*$")


def block_lines(path: Path, languages: tuple[str, ...]) -> list[tuple[str, int, list[str]]]:
    """The fenced blocks of ``path`` in one of ``languages``: (language, first line number,
    lines)."""
    blocks, inside, keep, start, lines, language = [], False, False, 0, [], ""
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        fence = _FENCE.match(line)
        if fence and not inside:  # an opening fence: ```sh
            language = fence.group(1)
            inside, keep, start, lines = True, language in languages, number + 1, []
        elif fence:  # the closing one
            if keep:
                blocks.append((language, start, lines))
            inside = False
        elif inside and keep:
            lines.append(line)
    return blocks


def is_command(text: str) -> bool:
    """An ``mmvs …`` command or a ``python examples/…`` one."""
    words = text.split()
    return bool(words) and (
        words[0] == "mmvs"
        or (words[0] == "python" and len(words) > 1 and words[1].startswith("examples/"))
    )


def _shown(path: Path) -> str:
    return str(path.relative_to(REPO)) if path.is_relative_to(REPO) else str(path)


def doc_commands(paths=DOCS) -> list[DocCommand]:
    """Every command of the ```sh and ```console blocks of ``paths`` (in a console block,
    the lines after a ``$ `` prompt: the others are output)."""
    commands = []
    for path in paths:
        for language, start, lines in block_lines(path, ("sh", "console")):
            text, first = "", start
            for offset, line in enumerate(lines):
                line = line.strip()
                if not text:
                    first = start + offset
                    if language == "console":
                        if not line.startswith("$ "):
                            continue
                        line = line[2:]
                text = f"{text} {line}".strip()
                if text.endswith("\\"):
                    text = text[:-1].rstrip()
                    continue
                text = " ".join(_COMMENT.sub("", text).split())
                if is_command(text):
                    commands.append(DocCommand(text, f"{_shown(path)}:{first}"))
                text = ""
    return commands


COMMANDS_OF_DOCS = list({c.text: c for c in doc_commands()}.values())


def kind(command: DocCommand) -> str:
    entry = COMMANDS[command.text]
    return entry[0] if isinstance(entry, tuple) else entry


def test_the_extraction_joins_lines_drops_comments_and_prompts(tmp_path):
    doc = tmp_path / "doc.md"
    doc.write_text(
        "```sh\nmmvs run a \\\n    --set x=1   # why\nmake demo\n```\n"
        "```python\nmmvs run not_a_command\n```\n"
        "```console\n$ mmvs list\nmmvs lists: its output\n$ python examples/x.py --y\n```\n",
        encoding="utf-8",
    )
    found = [(c.text, c.where.rsplit(":", 1)[1]) for c in doc_commands([doc])]
    assert found == [("mmvs run a --set x=1", "2"), ("mmvs list", "10"), (
        "python examples/x.py --y", "12")]  # fmt: skip


def test_every_docs_command_is_classified():
    found = {c.text for c in COMMANDS_OF_DOCS}
    unclassified = [f"{c.where}: {c.text}" for c in COMMANDS_OF_DOCS if c.text not in COMMANDS]
    assert not unclassified, "classify each in COMMANDS:\n" + "\n".join(unclassified)
    stale = sorted(set(COMMANDS) - found)
    assert not stale, "no doc has these any more; remove them from COMMANDS:\n" + "\n".join(stale)
    for text, entry in COMMANDS.items():
        assert entry in (RUN, LONG) or (entry[0] == PARSE and entry[1]), text


# ------------------------------------------------------------------------------------------
# Parse-checking
# ------------------------------------------------------------------------------------------


def _run_spec_checks(args) -> None:
    from mmvs_drake.experiments.compare import default_choices
    from mmvs_drake.experiments.run import spec_from_args

    spec = spec_from_args(args)
    scenario = spec.load()
    if getattr(args, "video_fps", None) is not None:
        assert scenario.camera.rendered, "--video-fps needs the rendered camera"
    if args.command == "compare":
        for choice in args.controllers or default_choices(spec):
            dataclasses.replace(spec, controller=choice).load()


def _faults_checks(args) -> None:
    from mmvs_drake.experiments.faults import case_spec, catalogue_from_args

    catalogue = catalogue_from_args(args)
    for case in catalogue.cases:
        spec = case_spec(catalogue, case)
        if case.expect_error:
            with pytest.raises(ValueError, match=re.escape(case.expect_error)):
                spec.load()
        else:
            spec.load()


def _sweep_checks(args) -> None:
    from mmvs_drake.campaigns.command import campaign_spec_from_args
    from mmvs_drake.campaigns.runner import campaign_tasks

    tasks = campaign_tasks(campaign_spec_from_args(args))
    for controller in args.controllers:  # the first case of each controller
        next(t for t in tasks if t.controller == controller).spec.load()


def _identify_checks(args) -> None:
    from mmvs_drake.robot.description import load_robot
    from mmvs_drake.robot.identification.command import chi_identified_path

    robot = load_robot(args.robot)
    assert not robot.holonomic, f"mmvs identify refuses the {robot.kind} {robot.name}"
    assert chi_identified_path(robot).is_file()


def _bench_checks(args) -> None:
    if not args.options:
        return
    help_text = io.StringIO()
    with contextlib.redirect_stdout(help_text), pytest.raises(SystemExit) as exit_:
        main(["bench", args.benchmark, "--help"])
    assert exit_.value.code == 0
    for option in (word for word in args.options if word.startswith("--")):
        assert option in help_text.getvalue(), f"mmvs bench {args.benchmark} has no {option}"


CHECKS = {
    "run": _run_spec_checks,
    "compare": _run_spec_checks,
    "diagram": _run_spec_checks,
    "faults": _faults_checks,
    "sweep": _sweep_checks,
    "identify": _identify_checks,
    "bench": _bench_checks,
}


def check_command(words: list[str]) -> None:
    """Parse ``mmvs …`` with the CLI's own parser, then load what the command loads first;
    ``python examples/…``: the script compiles."""
    if words[0] == "python":
        script = REPO / words[1]
        compile(script.read_text(encoding="utf-8"), str(script), "exec")
        return
    stderr = io.StringIO()
    with contextlib.redirect_stderr(stderr):
        try:
            args = make_parser().parse_args(words[1:])
        except SystemExit:
            pytest.fail(f"argparse refuses {shlex.join(words)}: {stderr.getvalue().strip()}")
    check = CHECKS.get(args.command)
    if check is not None:
        check(args)


@contextlib.contextmanager
def reader_folder(folder: Path, monkeypatch):
    """``folder`` as the reader's working folder: the current one, on the path, with the
    example controller, ``my_module.MyController`` and the README's ``my_scenario.yaml``."""
    shutil.copy(EXAMPLE, folder / EXAMPLE.name)
    (folder / "my_module.py").write_text(
        "from proportional_controller import ProportionalController as MyController\n",
        encoding="utf-8",
    )
    for _, _, lines in block_lines(REPO / "README.md", ("yaml",)):
        if lines and lines[0].strip() == "# my_scenario.yaml":
            (folder / "my_scenario.yaml").write_text("\n".join(lines) + "\n", encoding="utf-8")
    monkeypatch.chdir(folder)
    monkeypatch.syspath_prepend(str(folder))
    monkeypatch.setenv("PYTHONPATH", str(folder))  # for a campaign's worker processes
    yield
    for name in ("my_module", "proportional_controller"):
        sys.modules.pop(name, None)


@pytest.mark.parametrize("command", COMMANDS_OF_DOCS, ids=lambda c: c.text)
def test_docs_command_parses(command, tmp_path, monkeypatch):
    with reader_folder(tmp_path, monkeypatch):
        check_command(command.words)


# ------------------------------------------------------------------------------------------
# Running
# ------------------------------------------------------------------------------------------


def set_option(words: list[str], option: str, value: str) -> list[str]:
    """``words`` with ``option value`` (replacing the value it has, or appended)."""
    if option in words:
        i = words.index(option)
        return [*words[: i + 1], value, *words[i + 2 :]]
    return [*words, option, value]


def fast_argv(words: list[str]) -> list[str]:
    """The arguments of ``main()`` for the command ``words``, rewritten for speed."""
    argv = words[1:]
    for option, value in FAST_OPTIONS.get(argv[0], ()):
        argv = set_option(argv, option, value)
    return argv


def _check_run(args, out: str, code: int) -> None:
    from mmvs_drake.experiments.run import spec_from_args

    folder = Path(args.out or f"results/{Path(args.scenario[-1]).stem}")
    metrics = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))
    scenario = spec_from_args(args).load()
    assert metrics["sim_time_s"] == pytest.approx(0.5)
    assert metrics["controller"] == scenario.controller.label
    assert metrics["plant"] == scenario.robot.plant_name
    assert metrics["scenario"] == scenario.name
    if args.video_fps:
        assert list(folder.glob("camera.*")), "no camera video"


def _check_compare(args, out: str, code: int) -> None:
    from mmvs_drake.experiments.compare import default_choices
    from mmvs_drake.experiments.run import spec_from_args

    folder = Path(args.out or f"results/{Path(args.scenario[-1]).stem}_compare")
    rows = json.loads((folder / "comparison.json").read_text(encoding="utf-8"))
    choices = args.controllers or default_choices(spec_from_args(args))
    assert list(rows) == choices
    assert all(row["sim_time_s"] == pytest.approx(0.5) for row in rows.values())


def _check_diagram(args, out: str, code: int) -> None:
    svg = Path(args.out)
    for suffix in ("", "_root", "_station", "_controller"):
        path = svg.with_name(f"{svg.stem}{suffix}.svg")
        assert ET.parse(path).getroot().tag.endswith("svg"), path


def _check_list(args, out: str, code: int) -> None:
    from mmvs_drake.robot.description import available_robots
    from mmvs_drake.scenarios.scenario import available_scenarios

    for name in (*available_scenarios(), *available_robots(), "paper+fixed", "ibvs"):
        assert name in out, name


def _check_faults(args, out: str, code: int) -> None:
    """Every case ran; the paper's controller passes them all (docs/robots.md), another
    may fail one (docs/controllers.md: the example has no avoidance), which exits 1."""
    from mmvs_drake.experiments.faults import catalogue_from_args

    folder = Path(args.out or f"results/{Path(args.scenario or 'experiment2').stem}_faults")
    rows = json.loads((folder / "faults.json").read_text(encoding="utf-8"))
    assert [row["name"] for row in rows] == [c.name for c in catalogue_from_args(args).cases]
    assert all(row["completed"] for row in rows), rows
    passed = all(row["passed"] for row in rows)
    assert passed or args.controller is not None, rows
    assert code == (0 if passed else 1)


def _check_sweep(args, out: str, code: int) -> None:
    from mmvs_drake.campaigns.table import read_table

    frame = read_table(args.out)
    assert len(frame) == args.runs * len(args.controllers)
    assert sorted(set(frame["controller"])) == sorted(args.controllers)
    assert frame["completed"].all(), frame["error"].tolist()


def _check_report(args, out: str, code: int) -> None:
    from mmvs_drake.campaigns.table import read_table

    report = (Path(args.dir) / "report.md").read_text(encoding="utf-8")
    for controller in set(read_table(args.dir)["controller"]):
        assert controller in report


def _check_identify(args, out: str, code: int) -> None:
    from mmvs_drake.robot.description import load_robot
    from mmvs_drake.robot.identification.command import default_out_path

    path = args.out or default_out_path(load_robot(args.robot))
    chi = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    assert len(chi["chi"]) == 6 and chi["duration"] == args.duration


OUTPUT_CHECKS = {
    "run": _check_run,
    "compare": _check_compare,
    "diagram": _check_diagram,
    "list": _check_list,
    "faults": _check_faults,
    "sweep": _check_sweep,
    "report": _check_report,
    "identify": _check_identify,
}


def producer(command: DocCommand) -> DocCommand | None:
    """The docs command that makes what ``command`` reads: for ``mmvs report DIR`` the
    sweep with ``--out DIR`` nearest before it in the same doc."""
    words = command.words
    if words[1] != "report":
        return None
    doc, line = command.where.rsplit(":", 1)
    sweeps = [
        c
        for c in doc_commands([REPO / doc])
        if c.words[1] == "sweep"
        and int(c.where.rsplit(":", 1)[1]) < int(line)
        and c.words[c.words.index("--out") + 1] == words[2]
    ]
    assert sweeps, f"{command.where}: no sweep of the same doc writes {words[2]}"
    return sweeps[-1]


def run_command(command: DocCommand, capsys) -> None:
    """Runs ``command`` in the current folder (rewritten for speed), checks its outputs."""
    if command.words[0] == "python":  # an example script, run as ``python`` would
        script, *args = command.words[1:]
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(sys, "argv", [str(REPO / script), *args])
            runpy.run_path(str(REPO / script), run_name="__main__")
        return
    argv = fast_argv(command.words)
    code = main(argv)
    out, err = capsys.readouterr()
    allowed = (0, 1) if argv[0] == "faults" else (0,)  # faults: 1 when a case fails
    assert code in allowed, f"{command.where}: mmvs {shlex.join(argv)} exited {code}:\n{err}"
    OUTPUT_CHECKS[argv[0]](make_parser().parse_args(argv), out, code)


def _commands(kind_: str) -> list[DocCommand]:
    return [c for c in COMMANDS_OF_DOCS if c.text in COMMANDS and kind(c) == kind_]


@pytest.mark.slow
@pytest.mark.parametrize("command", _commands(RUN), ids=lambda c: c.text)
def test_docs_command_runs(command, tmp_path, monkeypatch, capsys):
    with reader_folder(tmp_path, monkeypatch):
        run_command(command, capsys)


@pytest.mark.slow
@pytest.mark.long
@pytest.mark.parametrize("command", _commands(LONG), ids=lambda c: c.text)
def test_long_docs_command_runs(command, tmp_path, monkeypatch, capsys):
    with reader_folder(tmp_path, monkeypatch):
        first = producer(command)
        if first is not None:
            run_command(first, capsys)
        run_command(command, capsys)
