#!/usr/bin/env python
"""Coverage-guided fuzzing of the point-cloud readers with atheris (libFuzzer for Python).

Each reader runs in its own process, under a 2 GiB address-space limit (RLIMIT_AS), seeded with
valid files of every encoding it reads. An input is a whole file; it passes when
``smokeclean.io.load`` returns a cloud or raises a SmokecleanError. A finding is any other
exception (a MemoryError, a Rust panic raised as a BaseException), a crash, or an input that
runs longer than ``--timeout`` seconds: it is printed and saved under
``<out>/<reader>/findings/``. When the process dies (a crash or a hang), it is restarted on the
same corpus until the time is used up. The corpus stays in ``<out>``, so a later run goes on
from it.

    python scripts/fuzz_readers.py --reader all --seconds 60
    nice -n 10 python scripts/fuzz_readers.py --reader las --seconds 900 --out /tmp/fuzz

Prints, per reader, the number of inputs run and the findings. Exit status 1 when there are
findings. Needs ``pip install atheris`` (the ``fuzz`` extra).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import resource
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

READERS = {"pcd": (".pcd",), "ply": (".ply",), "bin": (".bin",), "las": (".las", ".laz")}
ADDRESS_SPACE_BYTES = 2 << 30
COUNT_EVERY = 256  # inputs between updates of the count file


# --------------------------------------------------------------------------------------------
# Seeds: valid files of every encoding each reader takes
# --------------------------------------------------------------------------------------------

def _sample_cloud(n: int, count_fields: bool):
    import numpy as np

    from smokeclean.cloud import Cloud

    rng = np.random.default_rng(n)
    fields = {axis: rng.normal(0, 10, n).astype(np.float32) for axis in "xyz"}
    fields["intensity"] = rng.integers(0, 255, n).astype(np.float32)
    fields["ring"] = rng.integers(0, 16, n).astype(np.uint16)
    fields["t"] = rng.normal(size=n)
    fields["tag"] = rng.integers(-100, 100, n).astype(np.int8)
    if count_fields:
        fields["normal"] = rng.normal(size=(n, 3)).astype(np.float32)
        fields["stamp"] = rng.integers(0, 2**40, n)
    return Cloud(fields)


def write_seeds(reader: str, folder: Path) -> list[Path]:
    """Write the seed files of ``reader`` into ``folder``."""
    import numpy as np

    from smokeclean.cloud import Cloud
    from smokeclean.io import save

    folder.mkdir(parents=True, exist_ok=True)
    written = []
    if reader == "pcd":
        for n in (0, 1, 12):
            for data in ("binary", "binary_compressed", "ascii"):
                written.append(save(_sample_cloud(n, True), folder / f"{data}-{n}.pcd", data=data))
        organised = Cloud({**_sample_cloud(12, False).fields}, width=4, height=3)
        written.append(save(organised, folder / "organised.pcd"))
        xyz = np.arange(9, dtype=np.float32).reshape(3, 3)
        header = ("# .PCD v.5\nVERSION .5\nFIELDS x y z _ rgb\nSIZE 4 4 4 1 4\nTYPE F F F U U\n"
                  "COUNT 1 1 1 4 1\nPOINTS 3\nDATA ascii\n")
        rows = "".join(f"{a} {b} {c} 0 0 0 0 7\n" for a, b, c in xyz)
        (folder / "padded-old.pcd").write_text(header + rows)
        written.append(folder / "padded-old.pcd")
    elif reader == "ply":
        for n in (0, 1, 12):
            for data in ("binary", "ascii"):
                written.append(save(_sample_cloud(n, False), folder / f"{data}-{n}.ply",
                                    data=data))
        record = np.dtype([("x", ">f8"), ("y", ">f8"), ("z", ">f8"), ("red", "u1"),
                           ("quality", ">i2")])
        body = np.zeros(3, record)
        body["x"] = [1, 2, 3]
        header = ("ply\nformat binary_big_endian 1.0\ncomment by hand\nelement camera 1\n"
                  "property float32 f\nelement vertex 3\nproperty double x\nproperty double y\n"
                  "property double z\nproperty uint8 red\nproperty int16 quality\n"
                  "element face 1\nproperty list uchar int vertex_indices\nend_header\n")
        face = b"\x03" + np.array([0, 1, 2], ">i4").tobytes()
        (folder / "big-endian.ply").write_bytes(header.encode() + np.array([9.5], ">f4")
                                                .tobytes() + body.tobytes() + face)
        written.append(folder / "big-endian.ply")
    elif reader == "bin":
        for n in (0, 1, 12):
            cloud = _sample_cloud(n, False)
            written.append(save(cloud, folder / f"{n:06d}.bin", drop_fields=True))
    else:
        written += _las_seeds(folder)
    return written


def _las_seeds(folder: Path) -> list[Path]:
    import laspy
    import numpy as np

    written = []
    for point_format, ext, n in ((0, "las", 12), (3, "laz", 12), (6, "las", 12), (7, "laz", 12),
                                 (1, "las", 0), (6, "laz", 0)):
        header = laspy.LasHeader(point_format=point_format)
        header.add_extra_dims([laspy.ExtraBytesParams("range", "u4", offsets=[0.0],
                                                      scales=[0.004]),
                               laspy.ExtraBytesParams("normal", "3f4"),
                               laspy.ExtraBytesParams("label", "u1")])
        header.vlrs.append(laspy.VLR("smokeclean", 1, "seed", b"seed data"))
        if header.version.minor >= 4:
            header.evlrs = laspy.vlrs.vlrlist.VLRList([laspy.VLR("smokeclean", 2, "extended",
                                                                 b"evlr")])
        data = laspy.LasData(header)
        data.points = laspy.ScaleAwarePointRecord.zeros(n, header=header)
        rng = np.random.default_rng(point_format)
        data.x, data.y, data.z = (rng.normal(0, 10, n) for _ in range(3))
        data.intensity = rng.integers(0, 255, n)
        data.classification = rng.integers(0, 8, n)
        data["normal"] = rng.normal(size=(n, 3)).astype(np.float32)
        path = folder / f"format{point_format}-{n}.{ext}"
        data.write(str(path))
        written.append(path)
    return written


# --------------------------------------------------------------------------------------------
# The fuzzed process
# --------------------------------------------------------------------------------------------

def run_child(reader: str, seconds: int, timeout_s: int, out: Path) -> None:
    """Fuzz one reader until ``seconds`` have passed (does not return: libFuzzer exits)."""
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE_BYTES, ADDRESS_SPACE_BYTES))
    import atheris
    import numpy  # noqa: F401  (imported before instrumentation, so it is not instrumented)

    with atheris.instrument_imports(include=["smokeclean.io", "smokeclean.cloud", "laspy"]):
        import smokeclean.io
        from smokeclean.errors import SmokecleanError
        if reader == "las":
            import laspy  # noqa: F401

    base = out / reader
    findings = base / "findings"
    findings.mkdir(parents=True, exist_ok=True)
    count_file = base / "count"
    counted = int(count_file.read_text())
    scratch = Path(tempfile.mkdtemp(prefix=f"fuzz-{reader}-",
                                    dir="/dev/shm" if os.path.isdir("/dev/shm") else None))
    extension = READERS[reader][0]
    target = scratch / f"input{extension}"
    runs = 0

    def test_one_input(data: bytes) -> None:
        nonlocal runs
        runs += 1
        if runs % COUNT_EVERY == 0:
            count_file.write_text(str(counted + runs))
        target.write_bytes(data)
        try:
            smokeclean.io.load(target, format=reader)
        except SmokecleanError:
            pass
        except KeyboardInterrupt:
            raise
        except BaseException as error:  # noqa: BLE001 (every other exception is a finding)
            digest = hashlib.sha1(data).hexdigest()[:16]
            kind = f"{type(error).__module__}.{type(error).__name__}".removeprefix("builtins.")
            saved = findings / f"{kind}-{digest}{extension}"
            if not saved.exists():
                saved.write_bytes(data)
                saved.with_suffix(".txt").write_text(traceback.format_exc())
                print(f"FINDING {reader}: {kind}: {error} -> {saved}", flush=True)

    corpus = base / "corpus"
    seeds = base / "seeds"
    corpus.mkdir(parents=True, exist_ok=True)
    write_seeds(reader, seeds)
    argv = [sys.argv[0], str(corpus), str(seeds), f"-max_total_time={seconds}",
            f"-timeout={timeout_s}", "-rss_limit_mb=2048", "-max_len=16384",
            f"-artifact_prefix={findings}/", "-print_final_stats=1"]
    atheris.Setup(argv, test_one_input)
    atheris.Fuzz()


# --------------------------------------------------------------------------------------------
# The driver
# --------------------------------------------------------------------------------------------

def fuzz_reader(reader: str, seconds: int, timeout_s: int, out: Path) -> tuple[int, list[Path]]:
    """Run (and restart after crashes) one reader's fuzz process; return (inputs, findings)."""
    base = out / reader
    base.mkdir(parents=True, exist_ok=True)
    count_file = base / "count"  # inputs run so far, over every process of this reader
    count_file.write_text("0")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
           "MALLOC_ARENA_MAX": "2", "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    deadline = time.monotonic() + seconds
    while (left := int(deadline - time.monotonic())) > 0:
        before = int(count_file.read_text())
        artifacts = _artifacts(base)
        log = base / f"libfuzzer-{int(time.time())}.log"
        with open(log, "w") as stream:
            result = subprocess.run([sys.executable, __file__, "--child", reader,
                                     "--seconds", str(left), "--timeout", str(timeout_s),
                                     "--out", str(out)], env=env, stdout=stream,
                                    stderr=subprocess.STDOUT, check=False)
        lines = log.read_text(errors="replace").splitlines()
        for line in lines:
            if line.startswith("FINDING"):
                print(line, flush=True)
        done = [line for line in lines if line.startswith("Done ")]  # "Done 1234 runs in 60 s"
        if done:
            count_file.write_text(str(before + int(done[-1].split()[1])))
        if result.returncode == 0:
            break
        if _artifacts(base) == artifacts:  # died without a crash, hang or OOM input
            raise SystemExit(f"{reader}: the fuzz process failed (status {result.returncode}) "
                             f"before fuzzing; see {log}")
        print(f"{reader}: the fuzz process ended with status {result.returncode} (see {log}); "
              f"restarting", flush=True)
    findings = sorted(p for p in (base / "findings").iterdir() if p.suffix != ".txt")
    return int(count_file.read_text()), findings


def _artifacts(base: Path) -> set[str]:
    """The inputs libFuzzer saved for a crash, a hang or running out of memory."""
    folder = base / "findings"
    return {p.name for p in folder.glob("*-*")
            if p.name.split("-")[0] in ("crash", "timeout", "oom")} if folder.exists() else set()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reader", choices=[*READERS, "all"], default="all")
    parser.add_argument("--seconds", type=int, default=60, help="fuzzing time per reader")
    parser.add_argument("--timeout", type=int, default=10,
                        help="seconds one input may take before it counts as a hang")
    parser.add_argument("--out", type=Path, default=Path(tempfile.gettempdir()) / "smokeclean-fuzz",
                        help="corpus, findings and logs go here")
    parser.add_argument("--child", choices=list(READERS), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        run_child(args.child, args.seconds, args.timeout, args.out)
        return 0
    readers = list(READERS) if args.reader == "all" else [args.reader]
    total_findings = 0
    rows = []
    for reader in readers:
        started = time.monotonic()
        runs, findings = fuzz_reader(reader, args.seconds, args.timeout, args.out)
        rows.append((reader, runs, len(findings), time.monotonic() - started))
        total_findings += len(findings)
        for path in findings:
            print(f"  {reader} finding: {path}")
    print("\n| reader | inputs run | findings | seconds |\n|---|---:|---:|---:|")
    for reader, runs, found, seconds in rows:
        print(f"| {reader} | {runs} | {found} | {seconds:.0f} |")
    return 1 if total_findings else 0


if __name__ == "__main__":
    sys.exit(main())
