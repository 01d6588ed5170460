"""Adversarial suite (issue 12): every command, fed damaged, oversized, special and colliding
files and edge-case numbers.

Each case asserts that the command

* exits with a code of its documented set (``mrd``: 0, 2, 3; ``policy-runner``: 0, 2, 3, 4, 5),
  and with the stricter set the case names where the outcome is known (a refusal is 2);
* prints no ``Traceback`` and no ``panicked``;
* leaves every file of the shared input tree as it was (sha256 of each file it names, and the
  tree's listing: nothing added, removed or replaced: no lost file);
* finishes within 60 s (``SIGALRM`` in-process, ``timeout`` for subprocesses).

``mrd`` runs in-process through :func:`mrd.cli.main` (fast); ``policy-runner`` as a subprocess.
Nothing is skipped. FIFOs are not among the inputs: opening one without a writer blocks in
every reader (as ``cat`` does), which is not a defect of a command.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import stat
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from conftest import LOG_HEADER, MODEL, ROOT, RUNNER, make_weights
from mrd.cli import main

TIMEOUT_S = 60
MRD_CODES = frozenset({0, 2, 3})
RUNNER_CODES = frozenset({0, 2, 3, 4, 5})
REFUSED = frozenset({2})


@dataclass(frozen=True)
class Case:
    id: str
    tool: str
    """``mrd`` or ``runner``."""
    args: tuple[str, ...]
    """Arguments; ``{name}`` is a file of the shared tree, ``{tmp}`` the case's own directory."""
    codes: frozenset[int]


CASES: list[Case] = []


def case(tool: str, ident: str, *args: str, codes: frozenset[int] | None = None) -> None:
    default = MRD_CODES if tool == "mrd" else RUNNER_CODES
    CASES.append(Case(f"{tool}-{ident}", tool, args, default if codes is None else codes))


# -- the shared input tree --------------------------------------------------------------------------

SPECIAL = {"zero": "/dev/zero", "null": "/dev/null"}
"""Inputs that are devices (never written: every output check refuses them)."""

LOG_ROW = "0.005,0.1,0.01,-0.2,0.001,3\n"


def _build_tree(root: Path) -> None:
    w = make_weights(root / "w.bin")
    good = w.read_bytes()
    (root / "w_empty.bin").write_bytes(b"")
    (root / "w_garbage.bin").write_bytes(bytes(range(256)) * 8)
    (root / "w_trunc.bin").write_bytes(good[:60])
    flipped = bytearray(good)
    flipped[40] ^= 0xFF
    (root / "w_crc.bin").write_bytes(bytes(flipped))
    (root / "w_long.bin").write_bytes(good + b"\0")
    (root / "w_sparse.bin").touch()
    os.truncate(root / "w_sparse.bin", 1 << 30)
    (root / "w_link.bin").symlink_to(root / "w.bin")
    (root / "dangling").symlink_to(root / "nowhere")
    (root / "adir").mkdir()
    os.link(root / "w.bin", root / "hardlink.bin")
    (root / "alias").symlink_to(root)

    logs = {
        "log": LOG_HEADER + LOG_ROW * 20,
        "log_empty": "",
        "log_header": LOG_HEADER,
        "log_comment": "# nothing\n\n",
        "log_bom": "\ufeff" + LOG_HEADER + LOG_ROW,
        "log_crlf": (LOG_HEADER + LOG_ROW * 3).replace("\n", "\r\n"),
        "log_missing_col": "time_s,body_acc_mps2,body_vel_mps\n1,2,3\n",
        "log_dup_col": "action," + LOG_HEADER + "1," + LOG_ROW,
        "log_fields": LOG_HEADER + "0.005,0.1\n",
        "log_nan": LOG_HEADER + "0.005,nan,inf,-inf,1e400,3\n",
        "log_text": LOG_HEADER + "0.005,abc,0.01,-0.2,0.001,3\n",
        "log_action": LOG_HEADER + "0.005,0.1,0.01,-0.2,0.001,-7\n",
        "log_quote": LOG_HEADER.replace("action", "run") + '0.005,0.1,0.01,-0.2,0.001,"unterminated\n',
        "log_long": LOG_HEADER + "0.005,0.1,0.01,-0.2,0.001," + "9" * 70_000 + "\n",
        "log_many_cols": ",".join(f"c{k}" for k in range(5000)) + "," + LOG_HEADER,
    }
    for name, text in logs.items():
        (root / f"{name}.csv").write_text(text, encoding="utf-8", newline="")
    (root / "log_binary.csv").write_bytes(os.urandom(3000))
    (root / "log_latin1.csv").write_bytes(b"# caf\xe9\n" + LOG_HEADER.encode() + b"\xff\xfe\n")
    (root / "log_nul.csv").write_bytes(b"\0" * 100_000)

    cfgs = {
        "cfg": "[car]\nsprung_mass_kg = 300.0\n",
        "cfg_run": (MODEL.parent / "config.toml").read_text(encoding="utf-8"),
        "cfg_empty": "",
        "cfg_bom": "\ufeff[car]\nsprung_mass_kg = 300.0\n",
        "cfg_garbage": "[car\nthis is = = not toml\n",
        "cfg_unknown_section": "[engine]\npower_kw = 100\n",
        "cfg_unknown_key": "[car]\nmass = 1\n",
        "cfg_wrong_type": '[car]\nsprung_mass_kg = "heavy"\n',
        "cfg_bool": "[car]\nsprung_mass_kg = true\n",
        "cfg_negative": "[car]\nsprung_mass_kg = -1.0\n",
        "cfg_nan": "[car]\nsprung_mass_kg = nan\n",
        "cfg_inf": "[damper]\nc0_a_nspm = inf\n",
        "cfg_levels": "[env]\ncurrent_levels_a = [3.0, 1.0, 1.0]\n",
        "cfg_levels_empty": "[env]\ncurrent_levels_a = []\n",
        "cfg_levels_many": "[env]\ncurrent_levels_a = [" + ", ".join(str(k / 10) for k in range(30)) + "]\n",
        "cfg_tiny_period": "[sim]\ncontrol_period_s = 1e-300\n",
        "cfg_substeps": "[sim]\nsubsteps = 100000000000\n",
        "cfg_not_table": "car = 3\n",
        "cfg_train_bad": '[train]\nnum_envs = "many"\n',
        "cfg_train_list": "[train]\nagent = [1]\n",
        "cfg_train_huge": "[train]\nhidden_sizes = [1000000000]\n",
        "cfg_road_class": '[road]\nclass = "Z"\n',
        "cfg_big": "# " + "x" * (2 << 20) + "\n",
    }
    for name, text in cfgs.items():
        (root / f"{name}.toml").write_text(text, encoding="utf-8")
    (root / "cfg_latin1.toml").write_bytes(b"# caf\xe9\n[car]\n")

    t = [k * 0.001 for k in range(2501)]
    road = "t_s,z_m\n" + "".join(f"{x!r},{0.001 * (k % 7)!r}\n" for k, x in enumerate(t))
    roads = {
        "road": road,
        "road_bom": "\ufeff" + road,
        "road_empty": "",
        "road_header": "t_s,z_m\n",
        "road_bad_header": "time,height\n0,0\n1,1\n",
        "road_one_col": "t_s,z_m\n0\n1\n",
        "road_decreasing": "t_s,z_m\n0,0\n0.002,0\n0.001,0\n",
        "road_nan": "t_s,z_m\n0,nan\n0.001,0\n",
        "road_inf": "t_s,z_m\n0,0\ninf,0\n",
        "road_text": "t_s,z_m\n0,zero\n0.001,0\n",
        "road_short": "t_s,z_m\n0,0\n0.001,0\n",
        "road_same_time": "t_s,z_m\n" + "0.000000,0.0\n" * 3,
        "road_long": "t_s,z_m\n0,0\n10000000,0\n",
    }
    for name, text in roads.items():
        (root / f"{name}.csv").write_text(text, encoding="utf-8")
    (root / "road_binary.csv").write_bytes(os.urandom(2000))
    (root / "road_sparse.csv").touch()
    os.truncate(root / "road_sparse.csv", 300 << 20)

    rig_lines = (ROOT / "python" / "mrd" / "data" / "mr_damper_rig.csv").read_text().splitlines()
    header, rows = rig_lines[0], rig_lines[1:]
    small = [r for r in rows if r.split(",")[0] in ("0", "10")]
    rigs = {
        "rig": "\n".join([header, *small]) + "\n",
        "rig_bom": "\ufeff" + "\n".join([header, *small]) + "\n",
        "rig_empty": "",
        "rig_header": header + "\n",
        "rig_missing_col": "test_id,t_s,force_n\n0,0,1\n",
        "rig_nan": header + "\n0,0,0,0,nan\n0,0.002,0,0,1\n",
        "rig_text": header + "\n0,0,0,zero,1\n",
        "rig_fields": header + "\n0,0,0\n",
        "rig_noncontiguous": header + "\n0,0,0,0,1\n1,0,0,0,1\n0,0.002,0,0,1\n",
        "rig_current": header + "\n0,0,0,0,1\n0,0.002,0,1,1\n",
        "rig_time": header + "\n0,0.002,0,0,1\n0,0.001,0,0,1\n",
        "rig_zero_force": header + "\n0,0,0,0,0\n0,0.002,0.001,0,0\n0,0.004,0.002,0,0\n",
        "rig_high_current": header + "\n0,0,0,50,1\n0,0.002,0.001,50,2\n0,0.004,0.002,50,1\n",
        "rig_empty_id": header + "\n,0,0,0,1\n",
    }
    for name, text in rigs.items():
        (root / f"{name}.csv").write_text(text, encoding="utf-8")
    (root / "rig_binary.csv").write_bytes(os.urandom(2000))
    (root / "rig_sparse.csv").touch()
    os.truncate(root / "rig_sparse.csv", 200 << 20)

    run = root / "run"
    run.mkdir()
    shutil.copy(MODEL, run / "model.zip")
    shutil.copy(MODEL.parent / "config.toml", run / "config.toml")
    model = MODEL.read_bytes()
    (root / "model_garbage.zip").write_bytes(os.urandom(5000))
    (root / "model_empty.zip").write_bytes(b"")
    (root / "model_trunc.zip").write_bytes(model[: len(model) // 2])
    (root / "model_notzip.zip").write_text("PK but not really\n")
    for name, cfg in (("run_badcfg", "[env\n"), ("run_levels", "[env]\ncurrent_levels_a = [0.0, 1.0]\n")):
        (root / name).mkdir()
        shutil.copy(MODEL, root / name / "model.zip")
        (root / name / "config.toml").write_text(cfg)
    (root / "run_nocfg").mkdir()
    shutil.copy(MODEL, root / "run_nocfg" / "model.zip")
    for name in ("weights.bin", "actor.onnx", "export_check.json"):
        d = root / f"collide_{name.split('.')[0]}"
        d.mkdir()
        shutil.copy(MODEL, d / name)
        shutil.copy(MODEL.parent / "config.toml", d / "config.toml")

    run_cfg = (MODEL.parent / "config.toml").read_text()
    for name, ckpt in (
        ("done_run", model),
        ("ckpt_garbage", os.urandom(3000)),
        ("ckpt_trunc", model[:4000]),
        ("ckpt_empty", b""),
        ("ckpt_none", None),
    ):
        d = root / name
        d.mkdir()
        (d / "config.toml").write_text(run_cfg)
        if ckpt is not None:
            (d / "checkpoint.zip").write_bytes(ckpt)
    shutil.copy(MODEL, root / "done_run" / "model.zip")
    (root / "ckpt_dir").mkdir()
    (root / "ckpt_dir" / "config.toml").write_text(run_cfg)
    (root / "ckpt_dir" / "checkpoint.zip").mkdir()
    (root / "empty_dir").mkdir()
    (root / "run_badtrain").mkdir()
    (root / "run_badtrain" / "config.toml").write_text(run_cfg.replace("num_envs = 16", "num_envs = -3"))
    (root / "run_badtrain" / "checkpoint.zip").write_bytes(model)


def _signature(path: Path) -> tuple[object, ...]:
    st = os.lstat(path)
    if stat.S_ISREG(st.st_mode) and st.st_size <= 8 << 20:
        return ("file", hashlib.sha256(path.read_bytes()).hexdigest(), st.st_ino)
    if stat.S_ISLNK(st.st_mode):
        return ("link", os.readlink(path), st.st_ino)
    return ("other", stat.S_IFMT(st.st_mode), st.st_size, st.st_mtime_ns, st.st_ino)


def _tree(root: Path) -> dict[str, tuple[object, ...]]:
    out: dict[str, tuple[object, ...]] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = [d for d in dirnames if not os.path.islink(os.path.join(dirpath, d))]
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            out[str(p.relative_to(root))] = _signature(p)
    for name in os.listdir(root):
        p = root / name
        if p.is_symlink():
            out[name] = _signature(p)
    return out


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> Iterator[tuple[Path, dict[str, tuple[object, ...]]]]:
    root = tmp_path_factory.mktemp("inputs")
    _build_tree(root)
    yield root, _tree(root)


# -- the cases ------------------------------------------------------------------------------------

WEIGHTS = ["w", "w_empty", "w_garbage", "w_trunc", "w_crc", "w_long", "w_sparse", "w_link"]
BAD_PATHS = ["{zero}", "{null}", "{adir}", "{missing}", "{dangling}", "{tmp}/no/such/file"]
LOGS = [
    "log", "log_empty", "log_header", "log_comment", "log_bom", "log_crlf", "log_missing_col", "log_dup_col",
    "log_fields", "log_nan", "log_text", "log_action", "log_quote", "log_long", "log_many_cols", "log_binary",
    "log_latin1", "log_nul",
]  # fmt: skip
OUTPUTS_REFUSED = {
    "symlink": "{w_link.bin}",
    "devnull": "/dev/null",
    "devstdout": "/dev/stdout",
    "dir": "{adir}",
    "dir-slash": "{tmp}/newdir/",
    "dangling": "{dangling}",
    "empty-name": "",
}

"""Outputs every command refuses, whatever its inputs: none of them is a regular file."""


def same_as(path: str) -> dict[str, str]:
    """Other names of the input ``{path}``: itself, through the symlinked directory, and a hard
    link (for ``w.bin``)."""
    out = {"same": path, "alias-path": "{alias}/" + path.strip("{}")}
    if path == "{w.bin}":
        out["hardlink"] = "{hardlink.bin}"
    return out


# policy-runner: replay
for w in WEIGHTS:
    for out in ("", "{tmp}/a.csv"):
        extra = ("--out", out) if out else ()
        case("runner", f"replay-{w}{'-out' if out else ''}", "--weights", f"{{{w}.bin}}", "--log", "{log.csv}", *extra)
for bad in BAD_PATHS:
    case("runner", f"replay-weights-{bad.strip('{}').replace('/', '_')}", "--weights", bad, "--log", "{log.csv}")
    case("runner", f"replay-log-{bad.strip('{}').replace('/', '_')}", "--weights", "{w.bin}", "--log", bad)
for log in LOGS:
    for out in ("", "{tmp}/a.csv"):
        extra = ("--out", out) if out else ()
        case(
            "runner", f"replay-{log}{'-out' if out else ''}", "--weights", "{w.bin}", "--log", f"{{{log}.csv}}", *extra
        )
        case("runner", f"replay-{log}-json{'-out' if out else ''}", "--weights", "{w.bin}", "--log",
             f"{{{log}.csv}}", "--json", *extra)  # fmt: skip
REPLAY_INPUTS = {f"{k}-log": v for k, v in same_as("{log.csv}").items()}
REPLAY_INPUTS |= {f"{k}-weights": v for k, v in same_as("{w.bin}").items()}
for name, out in {**OUTPUTS_REFUSED, **REPLAY_INPUTS}.items():
    case("runner", f"replay-out-{name}", "--weights", "{w.bin}", "--log", "{log.csv}", "--out", out, codes=REFUSED)
for name, out in {**OUTPUTS_REFUSED, **same_as("{w.bin}")}.items():
    case("runner", f"simulate-logout-{name}", "--weights", "{w.bin}", "--simulate", "--duration", "0.5",
         "--log-out", out, codes=REFUSED)  # fmt: skip
case("runner", "replay-out-existing-file", "--weights", "{w.bin}", "--log", "{log.csv}", "--out", "{tmp}/existing",
     codes=frozenset({0}))  # fmt: skip
case("runner", "simulate-logout-ok", "--weights", "{w.bin}", "--simulate", "--duration", "0.5", "--log-out",
     "{tmp}/l.csv", codes=frozenset({0}))  # fmt: skip

# policy-runner: simulate and bench
for w in [*WEIGHTS, "zero", "null", "adir", "missing"]:
    path = SPECIAL.get(w, f"{{{w}.bin}}" if w.startswith("w") else f"{{{w}}}")
    case("runner", f"simulate-{w}", "--weights", path, "--simulate", "--duration", "0.5")
    case("runner", f"bench-{w}", "bench", "--weights", path, "--iterations", "100")
for flag, values in {
    "--road": ["Z", "", "CC", "c", "é"],
    "--speed": ["0", "-1", "41", "nan", "inf", "1e308", "abc", ""],
    "--duration": ["0", "-1", "nan", "inf", "1e-9", "1e8", "x"],
    "--seed": ["-1", "18446744073709551616", "1.5", "x"],
    "--current-lag": ["-0.01", "nan", "inf", "2", "10ms", ""],
}.items():
    for v in values:
        case("runner", f"simulate{flag}={v or 'empty'}", "--weights", "{w.bin}", "--simulate", "--duration", "0.5",
             f"{flag}={v}")  # fmt: skip
for v in ["0", "-1", "abc", "1e3", "18446744073709551616"]:
    case("runner", f"bench-iterations={v}", "bench", "--weights", "{w.bin}", f"--iterations={v}", codes=REFUSED)
for ident, args in {
    "no-args": (),
    "unknown": ("--frobnicate",),
    "twice": ("--weights", "{w.bin}", "--weights", "{w.bin}", "--log", "{log.csv}"),
    "no-value": ("--weights",),
    "no-mode": ("--weights", "{w.bin}"),
    "both-modes": ("--weights", "{w.bin}", "--simulate", "--log", "{log.csv}"),
    "switch-value": ("--weights", "{w.bin}", "--log", "{log.csv}", "--json=1"),
    "positional": ("stray",),
    "bench-out": ("bench", "--weights", "{w.bin}", "--out", "{tmp}/x"),
}.items():
    case("runner", f"usage-{ident}", *args, codes=REFUSED)
for ident, args in {"help": ("--help",), "h": ("-h",), "version": ("--version",)}.items():
    case("runner", f"usage-{ident}", *args, codes=frozenset({0}))

# mrd: commands that read a config
CONFIGS = [
    "cfg", "cfg_run", "cfg_empty", "cfg_bom", "cfg_garbage", "cfg_unknown_section", "cfg_unknown_key",
    "cfg_wrong_type", "cfg_bool", "cfg_negative", "cfg_nan", "cfg_inf", "cfg_levels", "cfg_levels_empty",
    "cfg_levels_many", "cfg_tiny_period", "cfg_substeps", "cfg_not_table", "cfg_train_bad", "cfg_train_list",
    "cfg_train_huge", "cfg_road_class", "cfg_big", "cfg_latin1",
]  # fmt: skip
VALID_CONFIGS = {"cfg", "cfg_run", "cfg_empty", "cfg_bom", "cfg_train_bad", "cfg_train_list", "cfg_train_huge", "null"}
"""Valid for the physics commands (they ignore [train]; /dev/null is an empty file)."""
VALID_TRAIN_CONFIGS = {"cfg", "cfg_run", "cfg_empty", "cfg_bom", "null"}
"""Valid for ``mrd train`` (it would train: not run here)."""
CONFIG_PATHS = [f"{{{c}.toml}}" for c in CONFIGS] + BAD_PATHS
for path in CONFIG_PATHS:
    name = path.strip("{}").removesuffix(".toml").replace("/", "_").replace("}", "")
    ok = name in VALID_CONFIGS
    physics = frozenset({0}) if ok else REFUSED
    case("mrd", f"simulate-config-{name}", "simulate", "--duration", "0.2", "--config", path, codes=physics)
    case("mrd", f"config-config-{name}", "config", "--config", path, codes=physics)
    case("mrd", f"damper-config-{name}", "damper", "--current", "0,1", "--json", "--config", path, codes=physics)
    if not ok:
        case("mrd", f"tune-skyhook-config-{name}", "tune-skyhook", "--config", path, codes=REFUSED)
        case("mrd", f"bench-sim-config-{name}", "bench", "sim", "--config", path, codes=REFUSED)
    if name not in VALID_TRAIN_CONFIGS:
        case("mrd", f"train-config-{name}", "train", "--config", path, "--out", "{tmp}/run", codes=REFUSED)

# mrd simulate: options and the road CSV
ROADS = [
    "road", "road_bom", "road_empty", "road_header", "road_bad_header", "road_one_col", "road_decreasing",
    "road_nan", "road_inf", "road_text", "road_short", "road_same_time", "road_binary", "road_sparse",
]  # fmt: skip
ROAD_PATHS = {r: f"{{{r}.csv}}" for r in ROADS} | {p.strip("{}").replace("}/", "_"): p for p in BAD_PATHS}
for r, path in ROAD_PATHS.items():
    ok = r in ("road", "road_bom")
    case("mrd", f"simulate-road-csv-{r.replace('/', '_')}", "simulate", "--duration", "0.2", "--road-csv", path,
         codes=frozenset({0}) if ok else REFUSED)  # fmt: skip
for flag, values in {
    "--speed": ["0", "-1", "41", "nan", "inf", "1e308", "x"],
    "--duration": ["0", "-1", "nan", "inf", "1e-12", "x"],
    "--seed": ["-1", "18446744073709551616", "1.5"],
    "--road": ["Z", "", "CD"],
    "--controller": ["lqr", ""],
    "--plot-window": ["0", "nan"],
}.items():
    for v in values:
        case("mrd", f"simulate{flag}={v or 'empty'}", "simulate", "--duration", "0.2", f"{flag}={v}", codes=REFUSED)
SIM_INPUTS = {f"{k}-config": v for k, v in same_as("{cfg.toml}").items()}
SIM_INPUTS |= {f"{k}-road": v for k, v in same_as("{road.csv}").items()}
for name, out in {**OUTPUTS_REFUSED, **SIM_INPUTS}.items():
    case("mrd", f"simulate-plot-{name}", "simulate", "--duration", "0.2", "--config", "{cfg.toml}", "--road-csv",
         "{road.csv}", "--plot", out, codes=REFUSED)  # fmt: skip
case("mrd", "simulate-road-csv-long-coverage", "simulate", "--road-csv", "{road_long.csv}", "--duration", "1e6",
     codes=REFUSED)  # fmt: skip
case("mrd", "simulate-plot-long", "simulate", "--duration", "1e7", "--plot", "{tmp}/p.png", codes=REFUSED)
case("mrd", "simulate-plot-long-all", "simulate", "--controller", "all", "--duration", "3601", "--plot",
     "{tmp}/p.png", codes=REFUSED)  # fmt: skip
case("mrd", "simulate-plot-ok", "simulate", "--duration", "0.2", "--plot", "{tmp}/p.png", codes=frozenset({0}))
case("mrd", "simulate-all-json", "simulate", "--duration", "0.2", "--controller", "all", "--json",
     codes=frozenset({0}))  # fmt: skip

# mrd road
for name, out in OUTPUTS_REFUSED.items():
    case("mrd", f"road-out-{name}", "road", "--duration", "0.5", "--out", out, codes=REFUSED)
    case("mrd", f"road-plot-{name}", "road", "--duration", "0.5", "--out", "{tmp}/r.csv", "--plot", out,
         codes=REFUSED)  # fmt: skip
case("mrd", "road-out-equals-plot", "road", "--duration", "0.5", "--out", "{tmp}/x", "--plot", "{tmp}/x",
     codes=REFUSED)  # fmt: skip
case("mrd", "road-ok", "road", "--duration", "0.5", "--out", "{tmp}/r.csv", codes=frozenset({0}))
case("mrd", "road-stdout", "road", "--duration", "0.5", "--out", "-", codes=frozenset({0}))
case("mrd", "road-new-parent", "road", "--duration", "0.5", "--out", "{tmp}/a/b/r.csv", codes=frozenset({0}))
case("mrd", "road-plot-ok", "road", "--duration", "0.5", "--out", "{tmp}/r.csv", "--plot", "{tmp}/r.png",
     codes=frozenset({0}))  # fmt: skip
for flag, values in {
    "--duration": ["0", "-1", "nan", "inf", "1e12", "0.00001", "x"],
    "--sample-period": ["0", "-1e-3", "nan", "1e-15", "inf"],
    "--speed": ["0", "41", "nan", "-5"],
    "--class": ["Z", "", "AB"],
    "--seed": ["-1", "18446744073709551616"],
}.items():
    for v in values:
        case("mrd", f"road{flag}={v or 'empty'}", "road", "--duration", "0.5", f"{flag}={v}", "--out",
             "{tmp}/r.csv", codes=REFUSED)  # fmt: skip

# mrd damper
for flag, values in {
    "--current": ["", "abc", "-1", "1e9", "nan", "inf", "0,,1", "1,2,3,4,5,6,7,8,9,10,11,12"],
    "--amplitude": ["0", "nan", "1e300", "-1"],
    "--frequency": ["0", "1e9", "inf"],
}.items():
    for v in values:
        case("mrd", f"damper{flag}={v or 'empty'}", "damper", "--json", f"{flag}={v}")
for name, out in {**OUTPUTS_REFUSED, **same_as("{cfg.toml}")}.items():
    case("mrd", f"damper-plot-{name}", "damper", "--config", "{cfg.toml}", "--plot", out, codes=REFUSED)

# mrd identify and bench identify
RIGS = [
    "rig", "rig_bom", "rig_empty", "rig_header", "rig_missing_col", "rig_nan", "rig_text", "rig_fields",
    "rig_noncontiguous", "rig_current", "rig_time", "rig_zero_force", "rig_high_current", "rig_empty_id",
    "rig_binary", "rig_sparse",
]  # fmt: skip
IDENTIFY = ("identify", "--budget", "90", "--population", "10", "--quiet", "--json")
for r in RIGS:
    ok = r in ("rig", "rig_bom")
    case("mrd", f"identify-data-{r}", *IDENTIFY, "--data", f"{{{r}.csv}}", codes=frozenset({0}) if ok else REFUSED)
    if not ok:
        case("mrd", f"bench-identify-data-{r}", "bench", "identify", "--data", f"{{{r}.csv}}", codes=REFUSED)
for bad in BAD_PATHS:
    case("mrd", f"identify-data-{bad.strip('{}').replace('/', '_')}", *IDENTIFY, "--data", bad, codes=REFUSED)
ID_INPUTS = {f"{k}-data": v for k, v in same_as("{rig.csv}").items()}
ID_INPUTS |= {f"{k}-config": v for k, v in same_as("{cfg.toml}").items()}
for name, out in {**OUTPUTS_REFUSED, **ID_INPUTS}.items():
    case("mrd", f"identify-out-{name}", *IDENTIFY, "--data", "{rig.csv}", "--config", "{cfg.toml}", "--out", out,
         codes=REFUSED)  # fmt: skip
    case("mrd", f"identify-plot-{name}", *IDENTIFY, "--data", "{rig.csv}", "--config", "{cfg.toml}", "--plot", out,
         codes=REFUSED)  # fmt: skip
case("mrd", "identify-out-equals-plot", *IDENTIFY, "--data", "{rig.csv}", "--out", "{tmp}/x", "--plot", "{tmp}/x",
     codes=REFUSED)  # fmt: skip
case("mrd", "identify-out-ok", *IDENTIFY, "--data", "{rig.csv}", "--out", "{tmp}/d.toml", codes=frozenset({0}))
for flag, values in {
    "--budget": ["5", "0", "-1", "1e9", "x", "1000000000"],
    "--population": ["1", "0", "100001"],
    "--threads": ["0", "1000"],
    "--seed": ["-1"],
    "--algorithm": ["pso"],
}.items():
    for v in values:
        case("mrd", f"identify{flag}={v}", "identify", "--data", "{rig_sparse.csv}", "--quiet", f"{flag}={v}",
             codes=REFUSED)  # fmt: skip

# mrd rig-data (writes only: every refusal)
for name, out in OUTPUTS_REFUSED.items():
    case("mrd", f"rig-data-out-{name}", "rig-data", "--out", out, codes=REFUSED)
case("mrd", "rig-data-seed", "rig-data", "--seed", "-1", "--out", "{tmp}/r.csv", codes=REFUSED)

# mrd tune-skyhook
for ident, args in {
    "roads": ("--roads", "Z"),
    "roads-empty": ("--roads", ""),
    "seeds": ("--seeds", "0"),
    "seeds-text": ("--seeds", "a,b"),
    "duration": ("--duration", "0"),
    "plot-config": ("--config", "{cfg.toml}", "--plot", "{cfg.toml}"),
    "plot-dir": ("--plot", "{adir}"),
    "plot-devnull": ("--plot", "/dev/null"),
    "plot-slash": ("--plot", "{tmp}/d/"),
}.items():
    case("mrd", f"tune-skyhook-{ident}", "tune-skyhook", "--duration", "0.5", *args, codes=REFUSED)

# mrd train (none of these may start training)
for ident, args in {
    "no-out": (),
    "out-holds-run": ("--out", "{done_run}"),
    "out-holds-config": ("--out", "{ckpt_none}"),
    "out-file": ("--out", "{w.bin}"),
    "out-symlink-file": ("--out", "{w_link.bin}"),
    "out-devnull": ("--out", "/dev/null"),
    "out-config-inside": ("--out", "{ckpt_none}", "--config", "{ckpt_none}/config.toml", "--force"),
    "num-envs-0": ("--out", "{tmp}/r", "--num-envs", "0"),
    "num-envs-huge": ("--out", "{tmp}/r", "--num-envs", "1048576"),
    "timesteps-0": ("--out", "{tmp}/r", "--timesteps", "0"),
    "timesteps-huge": ("--out", "{tmp}/r", "--timesteps", "100000000000000000000"),
    "timesteps-text": ("--out", "{tmp}/r", "--timesteps", "1e5"),
    "seed-neg": ("--out", "{tmp}/r", "--seed", "-1"),
    "seed-2-40": ("--out", "{tmp}/r", "--seed", str(2**40)),
    "agent": ("--out", "{tmp}/r", "--agent", "C"),
    "recipe": ("--out", "{tmp}/r", "--recipe", "dagger"),
    "resume-missing": ("--resume", "{missing}"),
    "resume-empty": ("--resume", "{empty_dir}"),
    "resume-file": ("--resume", "{w.bin}"),
    "resume-no-checkpoint": ("--resume", "{ckpt_none}"),
    "resume-garbage": ("--resume", "{ckpt_garbage}"),
    "resume-truncated": ("--resume", "{ckpt_trunc}"),
    "resume-empty-checkpoint": ("--resume", "{ckpt_empty}"),
    "resume-checkpoint-dir": ("--resume", "{ckpt_dir}"),
    "resume-no-resume-state": ("--resume", "{done_run}"),
    "resume-bad-config": ("--resume", "{run_badtrain}"),
    "resume-and-seed": ("--resume", "{done_run}", "--seed", "3"),
    "resume-and-force": ("--resume", "{done_run}", "--force"),
    "resume-and-out": ("--resume", "{done_run}", "--out", "{tmp}/r"),
    "resume-timesteps-0": ("--resume", "{done_run}", "--timesteps", "0"),
}.items():
    case("mrd", f"train-{ident}", "train", "--quiet", *args, codes=REFUSED)

# mrd evaluate (fast settings: one seed, half a second, no Skyhook sweep)
EVAL = ("evaluate", "--no-tune", "--seeds", "1", "--duration", "0.5", "--roads", "C", "--quiet", "--json")
MODELS = {
    "missing": "{missing}",
    "garbage": "{model_garbage.zip}",
    "empty": "{model_empty.zip}",
    "truncated": "{model_trunc.zip}",
    "notzip": "{model_notzip.zip}",
    "zero": "/dev/zero",
    "dir-without-model": "{empty_dir}",
    "bad-run-config": "{run_badcfg}",
    "other-levels": "{run_levels}",
    "weights-file": "{w.bin}",
    "config-file": "{cfg.toml}",
}
for name, m in MODELS.items():
    case("mrd", f"evaluate-model-{name}", *EVAL, "--model", m, codes=REFUSED)
    case("mrd", f"export-model-{name}", "export", "--model", m, "--out", "{tmp}/x", codes=REFUSED)
case("mrd", "evaluate-no-model", *EVAL, codes=REFUSED)
EVAL_INPUTS = {"model": "{run}/model.zip", "run-config": "{run}/config.toml", "alias-model": "{alias}/run/model.zip"}
for name, out in {**OUTPUTS_REFUSED, **EVAL_INPUTS}.items():
    case("mrd", f"evaluate-log-out-{name}", *EVAL, "--model", "{run}", "--log-out", out, codes=REFUSED)
for name, out in {
    "file": "{w.bin}",
    "symlink": "{w_link.bin}",
    "devnull": "/dev/null",
    "dangling": "{dangling}",
}.items():
    case("mrd", f"evaluate-plot-{name}", *EVAL, "--model", "{run}", "--plot", out, codes=REFUSED)
    case("mrd", f"export-out-{name}", "export", "--model", "{run}", "--out", out, codes=REFUSED)
for name in ("weights", "actor", "export_check"):
    case("mrd", f"export-out-collides-{name}", "export", "--model", f"{{collide_{name}}}/"
         + {"weights": "weights.bin", "actor": "actor.onnx", "export_check": "export_check.json"}[name],
         "--out", f"{{collide_{name}}}", "--precision", "f32,int8", codes=REFUSED)  # fmt: skip
for flag, values in {
    "--roads": ["Z", "", "CC"],
    "--seeds": ["0", "-1"],
    "--duration": ["0", "5000", "nan"],
    "--robustness": ["0"],
    "--robustness-road": ["CD"],
}.items():
    for v in values:
        case("mrd", f"evaluate{flag}={v or 'empty'}", *EVAL, "--model", "{run}", f"{flag}={v}", codes=REFUSED)
for flag, values in {
    "--levels-a": ["", "x", "3,2,1"],
    "--control-period": ["0", "2", "nan", "x"],
    "--obs-limit": ["1,2", "0,1,1,1", "inf,1,1,1"],
    "--fallback-level": ["-1", "99"],
    "--precision": ["f64", ""],
    "--input-layer": ["f32"],
}.items():
    for v in values:
        case("mrd", f"export{flag}={v or 'empty'}", "export", "--model", "{run}", "--out", "{tmp}/x", f"{flag}={v}",
             codes=REFUSED)  # fmt: skip
case("mrd", "evaluate-ok", *EVAL, "--model", "{run}", "--log-out", "{tmp}/log.csv", codes=frozenset({0}))

# help of every command
for cmd in (
    (), ("simulate",), ("road",), ("damper",), ("config",), ("bench",), ("bench", "sim"), ("bench", "env"),
    ("bench", "train"), ("bench", "runner"), ("bench", "identify"), ("identify",), ("train",), ("tune-skyhook",),
    ("rig-data",), ("reproduce",), ("evaluate",), ("export",),
):  # fmt: skip
    case("mrd", f"help-{'-'.join(cmd) or 'mrd'}", *cmd, "--help", codes=frozenset({0}))
for ident, args in {
    "no-command": (),
    "unknown-command": ("frobnicate",),
    "unknown-option": ("simulate", "--frobnicate"),
    "reproduce-out-file": ("reproduce", "--budget", "smoke", "--out", "{w.bin}"),
    "reproduce-out-devnull": ("reproduce", "--budget", "smoke", "--out", "/dev/null"),
    "bench-env-0": ("bench", "env", "--num-envs", "0"),
    "bench-env-huge": ("bench", "env", "--num-envs", "100000000"),
    "bench-env-text": ("bench", "env", "--num-envs", "a,b"),
    "bench-sim-repeats-0": ("bench", "sim", "--repeats", "0"),
    "bench-sim-duration-nan": ("bench", "sim", "--duration", "nan"),
    "bench-sim-duration-long": ("bench", "sim", "--duration", "1e7"),
    "bench-sim-repeats-huge": ("bench", "sim", "--repeats", "9" * 30),
    "tune-skyhook-duration-long": ("tune-skyhook", "--duration", "1e5"),
}.items():
    case("mrd", f"usage-{ident}", *args, codes=REFUSED)


# -- running a case -------------------------------------------------------------------------------


class Hang(BaseException):
    """The case ran past its time limit."""


def _on_alarm(_signum: int, _frame: object) -> None:
    raise Hang


def _resolve(args: tuple[str, ...], root: Path, tmp: Path) -> list[str]:
    names = {"tmp": str(tmp), "missing": str(root / "missing.bin")}
    names.update(SPECIAL)
    out = []
    for a in args:
        while "{" in a:
            start = a.index("{")
            end = a.index("}", start)
            key = a[start + 1 : end]
            value = names.get(key, str(root / key))
            a = a[:start] + value + a[end + 1 :]
        out.append(a)
    return out


def _named_paths(args: list[str], root: Path) -> list[Path]:
    return [Path(a) for a in args if a.startswith(str(root))]


@pytest.mark.parametrize("c", CASES, ids=[c.id for c in CASES])
def test_adversarial(c: Case, tree, tmp_path, capfd) -> None:
    root, before = tree
    (tmp_path / "existing").write_text("old\n")
    args = _resolve(c.args, root, tmp_path)
    if c.tool == "runner":
        if not RUNNER.is_file():
            pytest.fail(f"{RUNNER} is not built: run `make runner` (make test does)")
        try:
            p = subprocess.run([str(RUNNER), *args], capture_output=True, timeout=TIMEOUT_S, check=False)
        except subprocess.TimeoutExpired:
            pytest.fail(f"hang: {c.id} ran past {TIMEOUT_S} s")
        code, err = p.returncode, p.stderr.decode("utf-8", "replace")
    else:
        previous = signal.signal(signal.SIGALRM, _on_alarm)
        signal.alarm(TIMEOUT_S)
        try:
            try:
                code = main(args)
            except SystemExit as e:  # argparse: --help and usage errors
                code = e.code if isinstance(e.code, int) else 2
        except Hang:
            pytest.fail(f"hang: {c.id} ran past {TIMEOUT_S} s")
        finally:
            signal.alarm(0)
            signal.signal(signal.SIGALRM, previous)
        err = capfd.readouterr().err
    assert "Traceback" not in err, err
    assert "panicked" not in err, err
    assert code in c.codes, f"{c.id}: exit {code}, expected {sorted(c.codes)}: {err[-2000:]}"
    if code != 0:
        assert err.strip(), f"{c.id}: exit {code} without a message"
    # No input changed and nothing in the shared tree was added, removed or replaced.
    for p in _named_paths(args, root):
        key = str(p.relative_to(root)) if p != root else ""
        if key in before:
            assert _signature(p) == before[key], f"{c.id} changed {p}"
    after = _tree(root)
    assert after == before, f"{c.id} changed the input tree: {set(after) ^ set(before) or 'contents'}"
    if code != 0:
        assert (tmp_path / "existing").read_text() == "old\n"
        leftovers = [p.name for p in tmp_path.rglob(".*") if p.is_file()]
        assert not leftovers, f"{c.id} left temporary files {leftovers}"


def test_the_suite_has_at_least_300_cases() -> None:
    assert len(CASES) >= 300, len(CASES)
    assert len({c.id for c in CASES}) == len(CASES), "case ids must be unique"
    tools = {c.args[0] for c in CASES if c.tool == "mrd" and c.args}
    for cmd in ("simulate", "road", "damper", "config", "identify", "train", "tune-skyhook", "rig-data"):
        assert cmd in tools, cmd
    assert {"evaluate", "export", "bench", "reproduce"} <= tools
