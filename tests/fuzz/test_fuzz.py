"""The fuzzer: seeded mutants of the real files in ../shared/data and the examples.

In-process, every pure-Python reader gets its mutants with a time limit per case
(SIGALRM): each must return or raise a one-line CelHairError; anything else, or
running past the limit, fails with its seed. A sample of whole commands runs as
subprocesses under RLIMIT_AS 4 GiB: exit 0, or exit 2 with one line on stderr and
no traceback, within a bounded time.

A failing case is printed with its seed and appended to ``regressions.txt``
(``reader seed`` per line), which every run replays before the fresh seeds.
``CELHAIR_FUZZ_SEED`` picks the run's base seed (default: fixed, so ``make test``
is reproducible); ``CELHAIR_FUZZ_CASES`` the mutants per reader.
"""

from __future__ import annotations

import io
import json
import os
import random
import resource
import signal
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from celhair.errors import CelHairError
from tests.conftest import SHARED_DATA, run_celhair_process
from tests.fuzz.mutators import dump_json, glb, mutate_bytes, mutate_json

HERE = Path(__file__).parent
REGRESSIONS = HERE / "regressions.txt"
BASE_SEED = int(os.environ.get("CELHAIR_FUZZ_SEED", "20261215"))
CASES = int(os.environ.get("CELHAIR_FUZZ_CASES", "400"))  # 6 readers: 2,400 mutants a run
TIME_LIMIT_S = 10.0  # per in-process case: generous on a loaded 2-core machine
COMMAND_TIMEOUT_S = 120
ADDRESS_SPACE = 4 << 30


def _read_bytes(path: Path) -> bytes:
    return path.read_bytes()


def _glb_json(path: Path) -> dict:
    data = path.read_bytes()
    (length,) = np.frombuffer(data[12:16], "<u4")
    return json.loads(data[20 : 20 + int(length)])


class Corpus:
    """The seed files, read once."""

    def __init__(self, scratch: Path) -> None:
        from tests.importers.hair_files import synthetic_strands, write_data, write_hair

        vrm = SHARED_DATA / "vrm"
        self.vrm0 = _glb_json(vrm / "Godette_vrm_v4.vrm")
        self.vrm1 = [json.loads(p.read_text()) for p in sorted((vrm / "three-vrm-springbone").glob("*.gltf"))]
        points, counts = synthetic_strands(6, 5, seed=1)
        self.hair = write_hair(
            scratch / "seed.hair", points, counts, thickness=np.full(len(points), 0.1)
        ).read_bytes()
        self.data = write_data(scratch / "seed.data", points, counts).read_bytes()
        readme = SHARED_DATA / "hand-depth-sr305" / "readme.txt"
        self.readme = readme.read_bytes()
        self.sidecar = {"depth_unit": 0.000125, "fx": 476.0, "fy": 476.0, "cx": 313.7, "cy": 242.8, "fps": 30}
        self.session = _small_session(scratch / "seed.session.zip")
        self.calibration = {"matrix": np.eye(4).tolist()}


def _small_session(path: Path) -> dict[str, bytes]:
    from celhair.tracking.hid_events import HidEvent
    from celhair.tracking.session_file import SessionWriter
    from celhair.tracking.synthetic_source import SyntheticSource

    source = SyntheticSource(frames=2, seed=3)
    writer = SessionWriter(path, source.intrinsics, source.name)
    for frame in source:
        writer.add_frame(frame)
    writer.add_event(HidEvent(0.01, "05f3:00ff", bytes([1, 0])))
    writer.close()
    with zipfile.ZipFile(path) as z:
        return {name: z.read(name) for name in z.namelist()}


# ---- the readers: (name, make the mutant file, read it) ---------------------------------


def _vrm_mutant(corpus: Corpus, rng: random.Random, folder: Path) -> Path:
    if rng.random() < 0.5:
        doc, path = corpus.vrm0, folder / "m.vrm"
        text = dump_json(mutate_json(doc, rng))
        data = glb(text)
        if rng.random() < 0.3:
            data = mutate_bytes(data, rng)
    else:
        doc, path = rng.choice(corpus.vrm1), folder / "m.gltf"
        data = dump_json(mutate_json(doc, rng))
        if rng.random() < 0.2:
            data = mutate_bytes(data, rng)
    path.write_bytes(data)
    return path


def _read_vrm(path: Path) -> None:
    from celhair.importers import gltf
    from celhair.importers.vrm_springs import read_springs

    read_springs(gltf.read_gltf_json(path), path)


def _hair_mutant(corpus, rng, folder):
    path = folder / "m.hair"
    path.write_bytes(mutate_bytes(corpus.hair, rng))
    return path


def _read_hair(path):
    from celhair.importers.cem_hair import read_hair
    from celhair.importers.pipeline import ImportOptions, build_groom

    read_hair(path)
    build_groom(path, ImportOptions())  # derived values (radius from spacing) checked too


def _data_mutant(corpus, rng, folder):
    path = folder / "m.data"
    path.write_bytes(mutate_bytes(corpus.data, rng))
    return path


def _read_data(path):
    from celhair.importers.detect import detect_format
    from celhair.importers.pipeline import ImportOptions, build_groom

    detect_format(path)
    build_groom(path, ImportOptions())


def _sidecar_mutant(corpus, rng, folder):
    folder = folder / f"seq{rng.randrange(10**9)}"
    folder.mkdir()
    if rng.random() < 0.3:
        (folder / "readme.txt").write_bytes(mutate_bytes(corpus.readme, rng))
    else:
        data = dump_json(mutate_json(corpus.sidecar, rng))
        (folder / "depth.json").write_bytes(mutate_bytes(data, rng) if rng.random() < 0.2 else data)
    return folder


def _read_sidecar(folder):
    from celhair.tracking.depth_frame import Intrinsics
    from celhair.tracking.image_sequence import find_sidecar, sidecar_units

    found = find_sidecar(folder)
    if found is None:
        return
    data, path = found
    sidecar_units(data, path)
    Intrinsics.from_json({"width": 640, "height": 480, **data}, file=str(path))


def _session_mutant(corpus, rng, folder):
    parts = dict(corpus.session)
    meta = json.loads(parts["session.json"])
    roll = rng.random()
    if roll < 0.6:
        parts["session.json"] = dump_json(mutate_json(meta, rng))
    elif roll < 0.8:
        name = rng.choice(sorted(parts))
        parts[name] = mutate_bytes(parts[name], rng)
    else:
        name = rng.choice(sorted(parts))
        del parts[name]
    path = folder / "m.session.zip"
    buffer = io.BytesIO()
    with zipfile.ZipFile(
        buffer, "w", compression=rng.choice((zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED))
    ) as z:
        for name, data in parts.items():
            z.writestr(name, data)
    data = buffer.getvalue()
    path.write_bytes(mutate_bytes(data, rng) if rng.random() < 0.15 else data)
    return path


def _read_session(path):
    from celhair.tracking.session_file import SessionSource

    source = SessionSource(path)
    try:
        for _ in source:
            pass
    finally:
        source.close()


def _calibration_mutant(corpus, rng, folder):
    path = folder / "calib.json"
    path.write_bytes(dump_json(mutate_json(corpus.calibration, rng)))
    return path


def _read_calibration(path):
    from celhair.tracking.calibration import read_json

    read_json(path)


READERS = {
    "vrm": (_vrm_mutant, _read_vrm),
    "hair": (_hair_mutant, _read_hair),
    "data": (_data_mutant, _read_data),
    "sidecar": (_sidecar_mutant, _read_sidecar),
    "session": (_session_mutant, _read_session),
    "calibration": (_calibration_mutant, _read_calibration),
}


class _Timeout(Exception):
    pass


def _alarm(signum, frame):
    raise _Timeout


def _check_case(reader: str, seed: int, corpus: Corpus, folder: Path) -> str | None:
    """None when the mutant was read or refused on one line; else what went wrong."""
    make, read = READERS[reader]
    rng = random.Random(f"{reader}:{seed}")
    path = make(corpus, rng, folder)
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, TIME_LIMIT_S)
    try:
        read(path)
    except CelHairError as exc:
        if "\n" in str(exc) or not str(exc):
            return f"a multi-line or empty error: {str(exc)!r}"
    except _Timeout:
        return f"no answer within {TIME_LIMIT_S:g} s (a hang)"
    except RecursionError:
        return "RecursionError"
    except Exception as exc:  # noqa: BLE001  (any other exception is the finding)
        return f"{type(exc).__name__}: {str(exc)[:200]}"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    return None


def _regressions() -> list[tuple[str, int]]:
    if not REGRESSIONS.is_file():
        return []
    out = []
    for line in REGRESSIONS.read_text().splitlines():
        parts = line.split("#")[0].split()
        if len(parts) == 2 and parts[0] in READERS:
            out.append((parts[0], int(parts[1])))
    return out


def _keep(failures: list[tuple[str, int, str]]) -> None:
    known = set(_regressions())
    new = [(r, s) for r, s, _ in failures if (r, s) not in known]
    if new:
        with REGRESSIONS.open("a") as f:
            f.writelines(f"{r} {s}\n" for r, s in new)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory, shared_data):
    return Corpus(tmp_path_factory.mktemp("corpus"))


@pytest.mark.parametrize("reader", sorted(READERS))
def test_readers_survive_mutants(reader, corpus, tmp_path):
    """Regression seeds first, then CASES fresh seeds from the run's base seed."""
    seeds = [s for r, s in _regressions() if r == reader]
    seeds += [BASE_SEED + i for i in range(CASES)]
    failures = []
    for k, seed in enumerate(seeds):
        folder = tmp_path / str(k)
        folder.mkdir()
        problem = _check_case(reader, seed, corpus, folder)
        if problem is not None:
            failures.append((reader, seed, problem))
    _keep(failures)
    assert not failures, "\n".join(
        f"fuzz {r} seed {s}: {p}  (kept in {REGRESSIONS.name}; replay with "
        f"python -m tests.fuzz.replay {r} {s})"
        for r, s, p in failures[:20]
    )


# ---- whole commands, as subprocesses under an address-space limit ---------------------------


def _limited():
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE, ADDRESS_SPACE))


def _celhair(*args, cwd: Path) -> subprocess.CompletedProcess:
    return run_celhair_process(*args, cwd=cwd, timeout=COMMAND_TIMEOUT_S, preexec_fn=_limited)


def _usda_mutant(text: bytes, rng: random.Random) -> bytes:
    """USD text with a numeric or structural change (or raw byte damage)."""
    if rng.random() < 0.3:
        return mutate_bytes(text, rng)
    lines = text.decode().splitlines()
    for _ in range(rng.randrange(1, 4)):
        i = rng.randrange(len(lines))
        op = rng.randrange(3)
        if op == 0:
            del lines[i]
        elif op == 1:
            lines[i] = lines[i].replace(
                "0.", rng.choice(("1e30.", "-", "nan", "1e-30*0.", "9" * 40 + ".")), 1
            )
        else:
            lines[i] = lines[i].replace("[", rng.choice(("[[", "[-1, ", "[nan, ")), 1)
    return "\n".join(lines).encode()


COMMAND_SAMPLE = 40  # whole-command mutants per run: the subprocesses take most of the fuzz time


def test_whole_commands_survive_mutants(corpus, examples_dir, tmp_path):
    rng = random.Random(BASE_SEED)
    groom = (examples_dir / "side-tail" / "groom.usda").read_bytes()
    split = (examples_dir / "split-merge" / "groom.usda").read_bytes()
    curves = (SHARED_DATA / "usd" / "basisCurves.usda").read_bytes()
    failures = []
    for k in range(COMMAND_SAMPLE):
        case = tmp_path / f"case{k}"
        case.mkdir()
        kind = ("import-vrm", "import-hair", "info", "validate", "cook", "render", "sim", "track")[k % 8]
        seed = rng.randrange(10**9)
        r = random.Random(seed)
        if kind == "import-vrm":
            args = ("import", _vrm_mutant(corpus, r, case), "-o", case / "g.usda")
        elif kind == "import-hair":
            args = ("import", _hair_mutant(corpus, r, case), "-o", case / "g.usda")
        else:
            stage = case / "s.usda"
            stage.write_bytes(_usda_mutant(r.choice((groom, split, curves)), r))
            args = {
                "info": ("info", stage),
                "validate": ("validate", stage),
                "cook": ("cook", stage, "--to", "curves", "-o", case / "c.usda"),
                "render": (
                    "render",
                    stage,
                    "-o",
                    case / "r.####.exr",
                    "--res",
                    "32x18",
                    "--frames",
                    "1",
                    "-q",
                ),
                "sim": ("sim", stage, "--frames", "1-2", "-o", case / "sim.usdc", "-q"),
                "track": (
                    "track",
                    "--source",
                    f"session:{_session_mutant(corpus, r, case)}",
                    "--no-preview",
                    "--layer",
                    case / "t.usda",
                ),
            }[kind]
        try:
            done = _celhair(*args, cwd=case)
        except subprocess.TimeoutExpired:
            failures.append(f"{kind} seed {seed}: no answer within {COMMAND_TIMEOUT_S} s")
            continue
        lines = [line for line in done.stderr.splitlines() if line.strip()]
        ok_exit = done.returncode in (0, 1, 2) if kind == "validate" else done.returncode in (0, 2)
        if kind == "render" and done.returncode == 1:
            ok_exit = True  # a frame failed: reported, the rest go on
        bad = not ok_exit or "Traceback" in done.stderr or (done.returncode == 2 and len(lines) != 1)
        if bad:
            failures.append(f"{kind} seed {seed}: exit {done.returncode}: {done.stderr.strip()[-400:]}")
    assert not failures, "\n".join(failures)
