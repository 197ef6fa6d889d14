"""imitate's Ray driver: runs the cells of a sweep as tasks on a Ray cluster.

`imitate sweep SPEC --engine ray --address ADDR` writes this file (it is
compiled into the binary) next to the sweep and runs it with a Python that has
`ray`. Nothing is assumed shared between the machines: the binary, the MuJoCo
library beside it and each cell's demonstrations travel through Ray's object
store, each cell trains in a temporary folder on its worker, and the run
directory comes back as a tarball into the sweep directory.

Protocol with the binary: it passes the cells as JSON (id, the `imitate train`
arguments with the sweep's own paths, the cell's directory, its demonstration
file as the arguments name it and as config.toml records it); this script prints one JSON line per event (`start`, `done`, `retry`,
`failed`) on stdout.
"""

import argparse
import io
import json
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time


def emit(**event):
    print(json.dumps(event), flush=True)


def run_cell(binary, libs, demos, args, local_demos, local_dir, recorded_demos):
    """On a worker: trains one cell; returns (exit code, run dir as tar.gz, log tail, seconds)."""
    tmp = tempfile.mkdtemp(prefix="imitate-cell-")
    try:
        exe = os.path.join(tmp, "imitate")
        with open(exe, "wb") as f:
            f.write(binary)
        os.chmod(exe, 0o755)
        env = dict(os.environ)
        if libs:
            lib = os.path.join(tmp, "lib")
            os.mkdir(lib)
            for name, data in libs.items():
                with open(os.path.join(lib, name), "wb") as f:
                    f.write(data)
            env["LD_LIBRARY_PATH"] = lib + os.pathsep + env.get("LD_LIBRARY_PATH", "")
        d = os.path.join(tmp, "demos.npz")
        with open(d, "wb") as f:
            f.write(demos)
        out = os.path.join(tmp, "run")
        a = [d if x == local_demos else out if x == local_dir else x for x in args]
        t0 = time.time()
        p = subprocess.run([exe, *a], env=env, stdin=subprocess.DEVNULL,
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        secs = time.time() - t0
        log = "\n".join(l for l in p.stderr.splitlines() if l.strip())[-4000:]
        if p.returncode != 0 or not os.path.isdir(out):
            return p.returncode or 1, b"", log, secs
        # The run's config.toml names the worker's copy of the demonstrations:
        # give it the sweep's path, as the local engine writes it.
        cfg = os.path.join(out, "config.toml")
        text = open(cfg).read()
        for worker_path in {d, os.path.realpath(d)}:
            text = text.replace(json.dumps(worker_path), json.dumps(recorded_demos))
        with open(cfg, "w") as f:
            f.write(text)
        buf = io.BytesIO()
        with tarfile.open(fileobj=buf, mode="w:gz") as tar:
            tar.add(out, arcname=".",
                    filter=lambda t: None if t.name.endswith("resume.safetensors") else t)
        return 0, buf.getvalue(), log, secs
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def unpack(data, cell_dir):
    """Puts a returned run directory in place of the cell's (atomically: next to it, then renamed)."""
    parent = os.path.dirname(cell_dir)
    os.makedirs(parent, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix=".incoming-", dir=parent)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        try:
            tar.extractall(tmp, filter="data")
        except TypeError:  # Python without extraction filters (< 3.11.4): our own tarball
            tar.extractall(tmp)
    if os.path.isdir(cell_dir):
        shutil.rmtree(cell_dir)
    os.rename(tmp, cell_dir)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--address", required=True, help="the Ray cluster (HOST:PORT, or auto)")
    p.add_argument("--binary", required=True, help="the imitate binary every worker runs")
    p.add_argument("--lib-dir", help="folder of the MuJoCo library the binary links")
    p.add_argument("--cells", required=True, help="JSON list of the cells to run")
    p.add_argument("--retries", type=int, default=1)
    a = p.parse_args()
    try:
        import ray
    except ImportError:
        sys.exit(f"the Ray engine needs the `ray` package in {sys.executable} "
                 "(pip install ray), or pass --python PATH of a Python that has it")

    cells = json.load(open(a.cells))
    ray.init(address=a.address, log_to_driver=False, logging_level="ERROR")
    task = ray.remote(num_cpus=1, max_retries=0)(run_cell)
    binary = ray.put(open(a.binary, "rb").read())
    libs = {}
    if a.lib_dir and os.path.isdir(a.lib_dir):
        for name in os.listdir(a.lib_dir):
            path = os.path.join(a.lib_dir, name)
            # the real library files, not the linker script `libmujoco.so`
            if name.startswith("libmujoco.so.") and os.path.isfile(path):
                libs[name] = open(path, "rb").read()
    libs = ray.put(libs)
    demos = {c["demos"]: None for c in cells}
    for path in demos:
        demos[path] = ray.put(open(path, "rb").read())

    running = {}

    def submit(cell, attempt):
        ref = task.remote(binary, libs, demos[cell["demos"]], cell["args"], cell["demos"],
                          cell["dir"], cell["demos_abs"])
        running[ref] = (cell, attempt)
        emit(id=cell["id"], event="start", attempt=attempt)

    for c in cells:
        submit(c, 1)
    while running:
        [ref], _ = ray.wait(list(running), num_returns=1)
        cell, attempt = running.pop(ref)
        try:
            code, data, log, secs = ray.get(ref)
        except Exception as e:  # a worker died, the task could not run: an attempt failed
            code, data, log, secs = 1, b"", f"{type(e).__name__}: {e}"[-4000:], 0.0
        if code == 0:
            unpack(data, cell["dir"])
            emit(id=cell["id"], event="done", attempt=attempt, seconds=secs)
        elif attempt <= a.retries:
            emit(id=cell["id"], event="retry", attempt=attempt, error=log)
            submit(cell, attempt + 1)
        else:
            emit(id=cell["id"], event="failed", attempt=attempt, seconds=secs, error=log)


if __name__ == "__main__":
    main()
