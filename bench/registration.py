"""``pad bench registration``: what makes the assembly-state estimate fast, each against its
baseline in the same run, on the six-step task's slowest step (step 4: the nut on CP3, a small
symmetric part registered from eight starts).

- the whole state estimate (:func:`pad.core.registration.estimate_state`) on two threads
  (``core.parallel``) against one — the same state either way;
- point-to-plane ICP from eight starts on two threads against one — the same poses;
- the two RANSAC seeds on two threads against one after the other — the same poses;
- the simulated scanner's speck filter (DBSCAN at 6 mm) over the step's fused 1 mm scan:
  :func:`pad.core.pointcloud.cluster_dense` against Open3D's DBSCAN (:func:`~pad.core.
  pointcloud.cluster`) — the same labels. (The scan given is the filtered one; the filter drops
  a few dozen points of ~56 k.)

Each figure is the median of ``--repeats`` alternating rounds, in wall and in process CPU
seconds (Open3D's DBSCAN runs on every core); the scene is rendered and scanned once (seeded),
as ``pad eval registration`` does it.
"""
from __future__ import annotations

import time

import numpy as np

from pad.provenance import environment


def nut_step(seed: int):
    """(reference model CP3, nut model, assembled model CM4, estimate_state keywords) of the
    six-step task's step 4, built as ``pad eval registration`` builds its first repetition."""
    from pad.core import registration as REG
    from pad.evals.registration import STEP_MODELS, task_setup
    from pad.sims import scans

    cam = scans.scanner_camera()
    try:
        rng, truths, models, syms = task_setup(seed, 0, cam)
        v_ref = REG.part_voxel(models["red board"])
        prev, cp3 = None, None
        for i, truth in enumerate(truths[:4]):
            cm = scans.scan_assembly(truth.reference, truth.attached, rng, cam)
            ref_name, part_name = STEP_MODELS[i]
            ref = models.get(ref_name, cp3)
            kw = dict(previous=prev if 0 < i < 3 else None, seed=seed + i, voxel_reference=v_ref,
                      reference_sym=syms.get(ref_name), part_sym=syms[part_name])
            if i == 3:
                return ref, models[part_name], cm.xyz, kw
            prev = REG.estimate_state(ref, models[part_name], cm.xyz, **kw)
            if not prev.ok:
                raise RuntimeError(f"step {i + 1} of the benchmark's task failed: {prev.reason}")
            if i == 2:
                cp3 = REG.carry_forward(cm.xyz, prev.T_ref)
    finally:
        cam.close()
    raise RuntimeError("the task has fewer than four steps")


def _timed(fn) -> tuple[float, float, list]:
    """(wall s, this process's CPU s, the result as a list) of one call."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return (time.perf_counter() - t0, time.process_time() - c0,
            out if isinstance(out, list) else [out])


def measure(seed: int = 0, repeats: int = 5, progress=lambda s: None) -> dict:
    from scipy.spatial import cKDTree
    from scipy.spatial.transform import Rotation

    from pad.core import parallel
    from pad.core import pointcloud as pc
    from pad.core import registration as REG

    progress("rendering and scanning the task up to the nut's step")
    ref, nut, cm, kw = nut_step(seed)
    st = REG.estimate_state(ref, nut, cm, **kw)
    if not st.ok:
        raise RuntimeError(f"the nut's step failed: {st.reason}")
    v = REG.part_voxel(nut)
    rest = cm[np.linalg.norm(cm - st.T_part[:3, 3], axis=1) < 0.05]   # the nut's surroundings
    s_down, f_s = REG._features(nut, v, "source")
    t_down, f_t = REG._features(rest, v, "target")
    src, tgt = np.asarray(s_down.points), np.asarray(t_down.points)
    nrm, tree = np.asarray(t_down.normals), cKDTree(tgt)
    rng = np.random.default_rng(seed)
    starts = []          # the estimate, turned and shifted a little: eight seeded starts
    for _ in range(8):
        D = np.eye(4)
        D[:3, :3] = Rotation.from_rotvec(rng.normal(0, 0.2, 3)).as_matrix()
        D[:3, 3] = rng.normal(0, 0.003, 3)
        starts.append(st.T_part @ D)

    def estimate():
        return REG.estimate_state(ref, nut, cm, **kw).S

    def icp():
        return [T for T, _, _ in REG._icp_starts(src, tgt, starts, 2 * v, target_normals=nrm,
                                                 tree=tree, iterations=15)]

    def ransac(h):
        return pc.ransac_matching(src, tgt, f_s, f_t, 1.5 * v, seed=seed + 7919 * h,
                                  iterations=50_000)[0]

    def on(n_threads, fn):                    # fn with core.parallel on n threads
        def run():
            parallel.THREADS = n_threads          # 1: pool_map runs the items one by one
            return fn()
        return run

    # each figure: (PAD's way, the baseline, what each is)
    def seeds():
        return parallel.pool_map(ransac, range(2))

    two, one = "2 threads", "1 thread"
    cases = {"state estimate, nut's step [s]": (on(2, estimate), on(1, estimate), two, one),
             "ICP from 8 starts [s]": (on(2, icp), on(1, icp), two, one),
             "RANSAC, 2 seeds [s]": (on(2, seeds), on(1, seeds), two, one),
             "scanner's speck filter, fused scan [s]": (
                 lambda: pc.cluster_dense(cm, 0.006, 6), lambda: pc.cluster(cm, 0.006, 6),
                 "grid DBSCAN", "Open3D DBSCAN")}
    figures, threads = {}, parallel.THREADS
    try:
        for name, (ours, base, ours_is, base_is) in cases.items():
            progress(f"{name}: {ours_is} against {base_is}, {repeats} rounds")
            t_ours, t_base, c_ours, c_base, same = [], [], [], [], True
            for _ in range(repeats):          # alternating, so a drift hits both alike
                a, ca, x = _timed(ours)
                b, cb, y = _timed(base)
                t_ours.append(a)
                t_base.append(b)
                c_ours.append(ca)
                c_base.append(cb)
                same &= all(np.array_equal(p, q) for p, q in zip(x, y))
            figures[name] = {"ours": ours_is, "baseline": base_is,
                             "ours_s": round(float(np.median(t_ours)), 4),
                             "baseline_s": round(float(np.median(t_base)), 4),
                             "speedup": round(float(np.median(t_base) / np.median(t_ours)), 2),
                             "ours_cpu_s": round(float(np.median(c_ours)), 4),
                             "baseline_cpu_s": round(float(np.median(c_base)), 4),
                             "same_result": bool(same)}
    finally:
        parallel.THREADS = threads
    return {"benchmark": "registration", "seed": seed, "repeats": repeats,
            "nut_points": len(nut), "assembled_points": len(cm), "figures": figures}


def main(args) -> int:
    from rich.table import Table

    from pad.cli import _console, _print_json_last, run_with_status

    res = run_with_status("pad bench registration",
                          lambda progress: measure(args.seed, args.repeats, progress))
    t = Table(title=f"pad bench registration: the six-step task's nut step (seed {args.seed}, "
                    f"median of {args.repeats} rounds)")
    for col in ("figure", "PAD", "baseline", "speed-up", "CPU s (PAD / baseline)",
                "same result"):
        t.add_column(col)
    for name, f in res["figures"].items():
        t.add_row(name, f"{f['ours_s']:.4f} ({f['ours']})", f"{f['baseline_s']:.4f} "
                  f"({f['baseline']})", f"{f['speedup']:.2f}×",
                  f"{f['ours_cpu_s']:.3f} / {f['baseline_cpu_s']:.3f}",
                  "yes" if f["same_result"] else "NO")
    _console().print(t)
    if args.json:
        _print_json_last({**res, "environment": environment()})
    return 0 if all(f["same_result"] for f in res["figures"].values()) else 1
