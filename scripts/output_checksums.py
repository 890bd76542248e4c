"""Checksums of the command outputs on the sample data, for refactoring without change.

Runs ``analyse``, ``synth``, ``simulate``, ``fit``, ``budget`` and ``cool`` on the files
of ``sample_data/`` and prints one ``sha256  name`` line per output. Fields that change
from run to run (wall-clock times, the paths given on the command line) are removed from
JSON outputs before hashing; everything else is hashed byte for byte. Two runs of the same
code on the same machine and library versions give the same lines; compare the lines
before and after a restructuring that must not change behaviour::

    python scripts/output_checksums.py > before.txt
    # ... restructure ...
    python scripts/output_checksums.py > after.txt && diff before.txt after.txt
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "sample_data"
VOLATILE = {"elapsed_s", "x_real_time", "path", "out", "run_time_s", "cpu_time_s", "seconds"}
VOLATILE_SUFFIX = ("_per_s", "_per_cpu_s")


def _scrub(obj):
    if isinstance(obj, dict):
        return {
            k: _scrub(v)
            for k, v in obj.items()
            if k not in VOLATILE and not k.endswith(VOLATILE_SUFFIX)
        }
    if isinstance(obj, list):
        return [_scrub(v) for v in obj]
    return obj


def _digest(path: Path) -> str:
    data = path.read_bytes()
    if path.suffix == ".json":
        data = json.dumps(_scrub(json.loads(data)), sort_keys=True).encode()
    return hashlib.sha256(data).hexdigest()


def _run(*args: str, stdout: Path | None = None) -> None:
    cmd = [sys.executable, "-m", "bouncelab", *args]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    if res.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed: {res.stderr.strip()}")
    if stdout is not None:
        stdout.write_text(res.stdout)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        for wav in sorted(SAMPLES.glob("*.wav")):
            _run("analyse", str(wav), "--out", str(out / "analyse"))
        for toml in sorted(SAMPLES.glob("*.toml")):
            if toml.stem.endswith("_budget"):
                _run("budget", str(toml), "--json", stdout=out / f"budget_{toml.stem}.json")
                continue
            _run(
                "synth",
                str(toml),
                "--out",
                str(out / f"synth_{toml.stem}.wav"),
                "--truth",
                str(out / f"synth_{toml.stem}_truth.csv"),
                "--seed",
                "3",
            )
            _run(
                "simulate",
                str(toml),
                "--out",
                str(out / f"simulate_{toml.stem}.csv"),
                "--seed",
                "3",
            )
        truths = sorted(str(p) for p in SAMPLES.glob("*_truth.csv"))
        _run(
            "fit",
            *truths,
            "--bins",
            "4",
            "--min-samples",
            "10",
            "--seed",
            "1",
            "--out",
            str(out / "fit_calibration.json"),
        )
        for law in ("constant:0.9", "viscoelastic", "stochastic"):
            for kernel in ("serial", "blocked"):
                name = f"cool_{law.split(':')[0]}_{kernel}"
                _run(
                    "cool",
                    "--cor",
                    law,
                    "--particles",
                    "4000",
                    "--decades",
                    "3",
                    "--seed",
                    "2",
                    "--kernel",
                    kernel,
                    "--threads",
                    "1",
                    "--out",
                    str(out / f"{name}.csv"),
                    "--json",
                    stdout=out / f"{name}.json",
                )
        for path in sorted(p for p in out.rglob("*") if p.is_file()):
            if path.suffix in {".sqlite", ".parquet", ".lock"}:
                continue  # hold the same rows as the CSVs, with run metadata
            print(f"{_digest(path)}  {path.relative_to(out)}")


if __name__ == "__main__":
    main()
