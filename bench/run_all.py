"""Run every benchmark in bench/ (bench_*.py) one after another; print each one's output.

Each benchmark prints its figures and the ratio against the reference it names, measured in
the same run. Usage: make bench (or tools/env.sh python bench/run_all.py [name ...]).
"""
import pathlib
import subprocess
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent


def main(argv):
    wanted = set(argv[1:])
    scripts = sorted(p for p in HERE.glob('bench_*.py') if not wanted or p.stem in wanted or p.stem[6:] in wanted)
    failed = []
    for script in scripts:
        print(f'\n===== {script.name}', flush=True)
        started = time.monotonic()
        code = subprocess.call([sys.executable, str(script)])
        print(f'===== {script.name}: exit {code} in {time.monotonic() - started:.1f} s', flush=True)
        if code:
            failed.append(script.name)
    if failed:
        print(f'\nfailed: {", ".join(failed)}')
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
