"""``pad eval ...``: each evaluation prints its tables as markdown, draws them as PNGs into
``--out``, and with ``--json`` ends with one JSON object holding every figure."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from pad.core.sequence import EVIDENCE, VOTES_FROM

#: the object recognizer's measured confusion, written by ``pad eval objects --save-confusion``
OBJECT_CONFUSION = Path(__file__).with_name("object_confusion.json")
#: each simulated evaluation's defaults: test subjects, the training subject's repeats, each test
#: subject's (``pad sim layout`` lays the same sessions from them)
EVAL_DEFAULTS = {"breakfast": ("breakfast:2,3,4", 6, 3), "fine": ("fine:2,3,4,5", 10, 4),
                 "pad-actions": ("fine:2,3,4,5", 10, 4)}


def add_parsers(sub, fn) -> None:
    from pad.cli import POSITIVE_INT, SEED   # (pad.cli imports this module only when it builds
    #                                         its parser)

    p = sub.add_parser("eval", help="reproduce the dissertation's result tables")
    es = p.add_subparsers(dest="eval_cmd", required=True)

    def finish(q):
        """The options every evaluation ends with: --seed, --out (pictures), --json."""
        q.add_argument("--seed", type=SEED, default=0)
        q.add_argument("--out", default="pad-out/eval", help="folder for the PNG pictures")
        q.add_argument("--json", action="store_true")
        q.set_defaults(fn=fn)

    def common(q, subjects: str, train: int, test: int, unit: str = "repeats of the session"):
        q.add_argument("--test-subjects", default=subjects,
                       help=f"test subjects: a table with ids ({subjects}) or random:N "
                            "(new subjects drawn from --seed)")
        q.add_argument("--train-repeats", type=POSITIVE_INT, default=train,
                       help=f"{unit} by the training subject (subject 1)")
        q.add_argument("--test-repeats", type=POSITIVE_INT, default=test,
                       help=f"{unit} by each test subject")
        q.add_argument("--emission", choices=("categorical", "gaussian"), default="categorical",
                       help="low-level HMM emissions (the dissertation's: categorical)")
        q.add_argument("--objects", default=str(OBJECT_CONFUSION),
                       help="the object recognizer's measured confusion (JSON from "
                            "`pad eval objects --json`)")
        finish(q)

    q = es.add_parser("breakfast", help="ch. 3: Tables 3.3-3.5, Fig. 3.14")
    q.add_argument("--evidence", choices=EVIDENCE, default="soft",
                   help="what the high-level HMM is given of each execution: the share of its "
                        "windows deciding each pair (soft), or the majority decision (hard, "
                        "the dissertation's)")
    q.add_argument("--votes-from", choices=VOTES_FROM, default="low",
                   help="whose window decisions the high-level HMM observes, with the object "
                        "under the hand: the low-level HMMs' (low), or the Bayesian model's "
                        "(mid, the dissertation's), which counts P(A | O) twice")
    common(q, *EVAL_DEFAULTS["breakfast"],
           unit="routines until each action is performed this often")
    q = es.add_parser("breakfast-routine",
                      help="ch. 3: the high level when the routine alone tells pour/stir/fill "
                           "at one object apart, on the routines `pad eval breakfast --seed K` "
                           "draws for many K (no simulation)")
    q.add_argument("--seeds", type=POSITIVE_INT, default=1000, help="how many seeds, from --first-seed")
    q.add_argument("--first-seed", type=SEED, default=0)
    q.add_argument("--train-repeats", type=POSITIVE_INT, default=EVAL_DEFAULTS["breakfast"][1],
                   help="routines until each action is performed this often by the training "
                        "subject (as `pad eval breakfast`)")
    q.add_argument("--test-repeats", type=POSITIVE_INT, default=EVAL_DEFAULTS["breakfast"][2],
                   help="the same for each test subject (as `pad eval breakfast`)")
    q.add_argument("--test-sessions", type=POSITIVE_INT, default=3,
                   help="test subjects per seed (breakfast:2,3,4 and random:3 both have 3)")
    q.add_argument("--out", default="pad-out/eval", help="folder for the PNG picture")
    q.add_argument("--json", action="store_true")
    q.set_defaults(fn=fn)
    common(es.add_parser("fine", help="ch. 4: Tables 4.3, 4.5-4.7, Fig. 4.17"),
           *EVAL_DEFAULTS["fine"])
    common(es.add_parser("pad-actions", help="5.4.2: Tables 5.2, 5.3"),
           *EVAL_DEFAULTS["pad-actions"])
    q = es.add_parser("skeleton-real", help="low-level HMMs on real Kinect skeletons (Table 3.7)")
    q.add_argument("--dataset", choices=("utkinect",), default="utkinect")
    q.add_argument("--path", required=True, help="the dataset's folder")
    finish(q)
    q = es.add_parser("objects", help="object recognition in clutter and occlusion "
                                      "(Tables 3.2, 4.2, 5.1; Figs. 3.11, 4.9, 5.7)")
    q.add_argument("--scenes", type=POSITIVE_INT, default=10, help="scenes per object and condition")
    q.add_argument("--save-confusion", action="store_true",
                   help=f"also write the confusion the action evaluations use ({OBJECT_CONFUSION.name})")
    finish(q)
    q = es.add_parser("script", help="the six-step task N times, demonstration to script "
                                     "(5.4.3: states within 10 mm / 10°)")
    q.add_argument("--repeats", type=POSITIVE_INT, default=10)
    q.add_argument("--model", default="pad-out/models/pad-actions",
                   help="the action recognizer (`pad train`)")
    q.add_argument("--no-high-level", action="store_true",
                   help="steps as the Bayesian model decides them (the high-level stage off)")
    finish(q)
    q = es.add_parser("routines", help="the high-level HMM on assembly routines (3.3.4 / Table "
                                       "3.5 for PAD's steps): Bayesian model, online filter, "
                                       "one step late (fixed-lag), Viterbi")
    q.add_argument("--routines", type=POSITIVE_INT, default=8, help="assembly routines per test subject")
    q.add_argument("--test-subjects", default="fine:2,3,4,5",
                   help="test subjects: a table with ids (fine:2,3,4,5) or random:N (new "
                        "subjects drawn from --seed)")
    q.add_argument("--model", default="pad-out/models/pad-actions",
                   help="the action recognizer (`pad train`)")
    finish(q)
    q = es.add_parser("execution", help="ch. 6: the simulated Baxter runs the four-step task's "
                                        "scripts N times each (Table 6.1)")
    q.add_argument("--runs", type=POSITIVE_INT, default=20, help="runs of each script")
    q.add_argument("--script", default=None, help="also run this script file (e.g. the demo's)")
    finish(q)
    q = es.add_parser("gmr", help="GMM/GMR (Eq. 2.3-2.9) on reaching demonstrations and the "
                                  "real handwritten letters, against the gmr package")
    q.add_argument("--letters-path", default=None,
                   help="the letters2d folder (e.g. ../shared/data/letters2d); without it, "
                        "only the reaching demonstrations")
    q.add_argument("--letters", default=None, help="comma-separated letters (default A,S,W; "
                                                   "with --letters-path)")
    q.add_argument("--components", type=POSITIVE_INT, default=None,
                   help="GMM components for the letters (default 8; with --letters-path)")
    finish(q)
    q = es.add_parser("table-lift", help="ch. 2: reach by GMM/GMR on unseen table poses, "
                                         "random vs guided Q-learning (Fig. 2.7), lifting "
                                         "(Fig. 2.8)")
    q.add_argument("--runs", type=POSITIVE_INT, default=100, help="learning experiments per exploration")
    q.add_argument("--trials", type=POSITIVE_INT, default=100, help="trials per learning experiment")
    q.add_argument("--reach-poses", type=POSITIVE_INT, default=20, help="unseen table poses to reach")
    q.add_argument("--lift-runs", type=POSITIVE_INT, default=10, help="20 s lifts per controller")
    q.add_argument("--model-runs", type=POSITIVE_INT, default=30,
                   help="runs of 100 random trials the reference policy's MDP is estimated from")
    q.add_argument("--fine-runs", type=POSITIVE_INT, default=10,
                   help="runs of 100 trials training the 11-state variant")
    q.add_argument("--continuous-runs", type=POSITIVE_INT, default=20,
                   help="runs of 100 trials training the RBF variant")
    finish(q)
    q = es.add_parser("registration", help="assembly-state registration (Figs. 5.8, 5.9, "
                                           "Table 5.5)")
    finish(q)


def load_object_context(path: str):
    from .actions import ObjectContext

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{p}: no object confusion file (run `pad eval objects "
                         "--save-confusion`, or pass --objects FILE)")
    try:
        d = json.loads(p.read_text())
        table = d["confusion_all"] if "confusion_all" in d else d
        classes, conf = table["classes"], np.asarray(table["confusion"], float)
    except (ValueError, KeyError, TypeError, IndexError) as e:
        what = f"no field {e}" if isinstance(e, KeyError) else str(e)
        raise ValueError(f"{p}: not an object confusion file ({what}; `pad eval objects "
                         "--save-confusion` writes one)") from None
    if conf.ndim != 2 or conf.shape[0] != len(classes) or conf.shape[1] < len(classes):
        raise ValueError(f"{p}: confusion is {conf.shape} for {len(classes)} classes")
    from pad.sims import catalog

    unknown = [c for c in classes if not isinstance(c, str) or c not in catalog.CATALOG]
    if unknown:
        raise ValueError(f"{p}: classes {unknown[:3]} are not objects of the catalog "
                         f"({', '.join(catalog.CATALOG)})")
    if not np.all(np.isfinite(conf)) or (conf < 0).any():
        raise ValueError(f"{p}: the confusion holds a negative or non-finite count")
    empty = [c for c, row in zip(classes, conf) if not row.sum() > 0]
    if empty:
        raise ValueError(f"{p}: no scene counted for {empty[:3]} (their rows are all zero)")
    return ObjectContext(classes, conf), str(p)


def combined_confusion(res: dict) -> dict:
    """One confusion over every class the recognizer was tested on: the parts-and-tools and the
    breakfast sets are tested in separate scenes, so the matrix is block-diagonal; the last
    column is "not detected"."""
    sets = [res["parts_tools"]] + ([res["breakfast"]] if "breakfast" in res else [])
    classes = [c for s in sets for c in s["classes"]]
    n = len(classes)
    conf = np.zeros((n, n + 1))
    k = 0
    for s in sets:
        c = np.asarray(s["overall"]["confusion"], float)
        m = len(s["classes"])
        conf[k:k + m, k:k + m] = c[:, :m]
        conf[k:k + m, n] = c[:, m:].sum(1)
        k += m
    return {"classes": classes, "confusion": conf.tolist()}


def subjects_spec(spec: str, seed: int, train_table: str = "fine") -> str:
    """``random:N`` takes its seed from ``--seed`` (+ 7919, so test subjects never coincide
    with a session seed's draws); a table's subjects must leave out ``train_table``'s subject 1,
    whom the evaluation trains on."""
    parts = spec.split(":")
    if parts[0] == "random" and len(parts) == 2:
        if not parts[1]:
            raise ValueError(f"--test-subjects {spec!r}: write random:N (N new subjects)")
        return f"random:{parts[1]}:{seed + 7919}"
    if parts[0] == train_table:   # the training subject is that table's subject 1
        from pad.core.anthropometry import subject_set

        if any(s.id == "1" for s in subject_set(spec)):
            raise ValueError(f"--test-subjects {spec!r}: subject 1 is the training subject; "
                             f"test on the others (e.g. {parts[0]}:2,3)")
    return spec


def _show_levels(levels: dict, path: Path, title: str, print_md) -> str:
    """Each level's confusion as markdown, and all of them as one PNG (its path)."""
    from pad.plots import confusion_grid

    from . import report

    for name, table in levels.items():
        print_md(report.markdown(table, name))
    panels = [(name, table["classes"] + [report.NOT_DETECTED], np.asarray(table["confusion"]))
              for name, table in levels.items()]
    return str(confusion_grid(path, panels, title=title))


def run(args, progress, print_md) -> dict:
    """Run the evaluation ``args.eval_cmd``; returns its JSON-able result."""
    from . import report

    out = Path(args.out)
    cmd = args.eval_cmd
    if cmd in ("breakfast", "fine", "pad-actions"):
        from . import actions as EA

        ctx, ctx_file = load_object_context(args.objects)
        subjects = subjects_spec(args.test_subjects, args.seed,
                                 "breakfast" if cmd == "breakfast" else "fine")
        if cmd == "breakfast":
            res = EA.evaluate_breakfast(ctx, args.train_repeats, args.test_repeats, subjects,
                                        args.seed, args.emission, progress, args.evidence,
                                        args.votes_from)
        else:
            res = EA.evaluate_assembly(cmd, ctx, args.train_repeats, args.test_repeats, subjects,
                                       args.seed, args.emission, progress)
        res["object_confusion_file"] = ctx_file
        pngs = [_show_levels(res["levels"], out / f"{cmd}-confusion.png",
                             f"{cmd}: trained on subject 1, tested on "
                             f"{', '.join(res['test_subjects'])}", print_md)]
        print_md(report.hard_markdown(res["hard_classes"]))
        if "online_errors" in res:
            e = res["online_errors"]
            print_md(f"**the online high level's {e['n']} errors**: the object it observed "
                     f"wrong or missing in {e['own object wrong or missing']}, right after an "
                     "execution whose object was in "
                     f"{e['after an execution whose object was wrong or missing']}; one step "
                     f"late gets {e['right one step late']} of them right")
        if "final_level_errors" in res:
            e = res["final_level_errors"]
            print_md(f"**the final level's {e['n']} error{'s' * (e['n'] != 1)}** ({e['level']}): "
                     f"not detected {e['not detected']}; no tool by the hand "
                     f"{e['no tool by the hand']}, another tool by the hand "
                     f"{e['another tool by the hand']}; the tool in use not seen "
                     f"{e['tool in use not seen']}, another tool seen {e['another tool seen']}; "
                     f"no part by the hand {e['no part by the hand']}, another part by the "
                     f"hand {e['another part by the hand']}; the part not seen or taken for "
                     f"another {e['part not seen or taken for another']}; the objects seen "
                     f"right {e['objects seen right']}. Of the "
                     f"{e['executions with a tool in use']} executions with a tool in use, it "
                     f"was not by the hand in {e['their tool not by the hand']}; the object "
                     f"recognizer's draw did not see it as a tool in {e['their tool not seen']} "
                     f"and took it for another in {e['their tool taken for another']}")
        if "alike_votes_pooled" in res:
            c = res["alike_votes_pooled"]
            print_md("**the high level with pour/stir/fill's votes at one object pooled** (how "
                     "the votes split among them unheard; the share outside them still heard): "
                     f"online {c['online']:.3f}, one step late {c['one step late']:.3f}")
        if "adapted_to_subject" in res:
            c = res["adapted_to_subject"]
            print_md("**the high level with B_h's action component adapted online to each test "
                     f"subject**: online {c['online']:.3f}, one step late "
                     f"{c['one step late']:.3f}")
        if "routine_alone" in res:
            c = res["routine_alone"]
            print_md(f"**the routine alone**, every object and other action right and "
                     f"{'/'.join(c['alike'])} at one object without motion evidence: "
                     f"online {c['online']:.3f}, one step late {c['one step late']:.3f}")
        per_subject = res.get("per_subject") or res.get("per_subject (Fig. 3.14)")
        pngs.append(str(report.subject_bars(per_subject, f"{cmd}: accuracy per subject",
                                            out / f"{cmd}-subjects.png")))
        res["png"] = pngs
        return res
    if cmd == "breakfast-routine":
        from .actions import evaluate_breakfast_routine

        res = evaluate_breakfast_routine(range(args.first_seed, args.first_seed + args.seeds),
                                         args.train_repeats, args.test_repeats,
                                         args.test_sessions, progress)
        rows = "".join(f"| {how} | {f['mean']:.3f} | {f['min']:.3f} – {f['max']:.3f} | "
                       f"{f['seeds_at_or_above_0.95']} of {args.seeds} |\n"
                       for how, f in ((h, res[h]) for h in ("online", "one step late")))
        print_md(f"**the routine alone** ({'/'.join(res['alike'])} at one object without "
                 "motion evidence, every object and other action right), seeds "
                 f"{res['seeds'][0]}–{res['seeds'][1]}:\n\n| high level | mean | range | "
                 "≥ 0.95 |\n|---|---|---|---|\n" + rows)
        res["png"] = [str(report.level_histogram(
            {h: [row[1 + k] for row in res["per_seed"]]
             for k, h in enumerate(("online", "one step late"))}, 0.95,
            f"breakfast, the routine alone: {args.seeds} seeds' test sets",
            out / "breakfast-routine.png"))]
        return res
    if cmd == "skeleton-real":
        from .skeleton_real import evaluate

        res = evaluate(args.path, args.dataset, args.seed, progress)
        for name, table in res["results"].items():
            print_md(report.markdown(table, name))
        from pad.plots import confusion_grid

        best = res["results"][res["best"]]
        res["png"] = [str(confusion_grid(out / "skeleton-real-confusion.png",
                                         [(res["best"], best["classes"] + [report.NOT_DETECTED],
                                           np.asarray(best["confusion"]))]))]
        return res
    if cmd == "objects":
        from .objects import evaluate_objects

        res = evaluate_objects(args.seed, args.scenes, progress=progress)
        from pad.plots import confusion_grid

        panels = []
        for set_name, table in (("parts and tools (Tables 4.2, 5.1)", res["parts_tools"]),
                                ("breakfast objects (Table 3.2)", res.get("breakfast"))):
            if table is None:
                continue
            print_md(report.markdown({**table["overall"], "classes": table["classes"]},
                                     f"{set_name}: all conditions"))
            for cond, t in table["conditions"].items():
                print_md(report.markdown({**t, "classes": table["classes"]},
                                         f"{set_name}: {cond}"))
            panels.append((set_name, table["classes"] + [report.NOT_DETECTED],
                           np.asarray(table["overall"]["confusion"])))
        res["png"] = [str(confusion_grid(out / "objects-confusion.png", panels))]
        res["confusion_all"] = combined_confusion(res)
        if args.save_confusion:
            OBJECT_CONFUSION.write_text(json.dumps(
                {"confusion_all": res["confusion_all"], "seed": args.seed,
                 "scenes_per_object": args.scenes,
                 "written_by": "pad eval objects --save-confusion"}, indent=1) + "\n")
            print(f"object confusion written to {OBJECT_CONFUSION}")
        return res
    if cmd == "script":
        from .script import evaluate_script

        res = evaluate_script(args.model, args.repeats, args.seed, not args.no_high_level,
                              progress)
        print_md("| figure | value | target |\n|---|---|---|\n"
                 f"| steps with action, tool and parts right | {res['steps_right']}/"
                 f"{res['steps']} ({res['share_right']:.2f}) | ≥ 0.95 |\n"
                 f"| state error median / worst (mm) | {res['state_error_mm']['median']} / "
                 f"{res['state_error_mm']['worst']} | ≤ 2 / ≤ 5 |\n"
                 f"| state error median / worst (°) | {res['state_error_deg']['median']} / "
                 f"{res['state_error_deg']['worst']} | ≤ 1 / ≤ 3 |\n"
                 f"| registration per step median / worst (s) | "
                 f"{res['registration_s']['median']} / {res['registration_s']['worst']} | ≤ 0.3 |")
        return res
    if cmd == "routines":
        from .routines import evaluate_routines

        res = evaluate_routines(args.model, args.routines,
                                subjects_spec(args.test_subjects, args.seed), args.seed, progress)
        res["png"] = [_show_levels(res["levels"], out / "routines-confusion.png",
                                   "assembly routines: trained on subject 1, tested on "
                                   f"{', '.join(res['test_subjects'])}", print_md)]
        print_md("| level | steps with action, part and tool right |\n|---|---|\n" + "".join(
            f"| {lv} | {v:.3f} |\n" for lv, v in res["steps_right_action_part_tool"].items()))
        res["png"].append(str(report.subject_bars(
            res["per_subject"], "steps right (action, part, tool)", out / "routines-subjects.png")))
        return res
    if cmd == "execution":
        from .execution import evaluate_execution, markdown

        if args.script:     # checked before the basic actions are learned
            from pad.cli import read_executable_script

            read_executable_script(args.script)
        res = evaluate_execution(args.runs, args.seed, args.script, progress, out)
        print_md(markdown(res))
        return res
    if cmd == "gmr":
        from .gmr import evaluate_gmr

        given = [o for o, v in (("--letters", args.letters), ("--components", args.components))
                 if v is not None]
        if args.letters_path is None and given:
            raise ValueError(f"{given[0]} applies to the handwritten letters: give "
                             "--letters-path DIR too (e.g. ../shared/data/letters2d)")
        text = "A,S,W" if args.letters is None else args.letters
        components = 8 if args.components is None else args.components
        letters = [x.strip() for x in text.split(",") if x.strip()]
        if args.letters_path is not None and not letters:
            raise ValueError(f"--letters {text!r}: no letter named (e.g. A,S,W)")
        odd = [x for x in letters if "/" in x or "\\" in x or x.startswith(".")]
        if odd:   # (a path here would name a picture outside --out)
            raise ValueError(f"--letters {text}: letter names, e.g. A,S,W; got {odd[0]!r}")
        res = evaluate_gmr(args.letters_path, letters, components, args.seed, out,
                           progress)
        rows = "".join(f"| {n} | {f['demonstrations']} | {f['components']} | "
                       f"{f['rms_to_demo_mean']} | {f['demo_spread_rms']} | "
                       f"{' / '.join(map(str, f['sigma_start_mid_end']))} | "
                       f"{f['max_diff_to_gmr_package']} |\n" for n, f in res["sets"].items())
        print_md("| data | demos | K | GMR mean to demo mean (RMS) | demo spread (RMS) | "
                 "σ start / mid / end | max diff to `gmr` |\n|---|---|---|---|---|---|---|\n"
                 + rows)
        return res
    if cmd == "table-lift":
        from .table_lift import evaluate_table_lift, markdown

        res = evaluate_table_lift(args.runs, args.trials, args.seed, out, progress,
                                  args.reach_poses, args.lift_runs, args.model_runs,
                                  args.fine_runs, args.continuous_runs)
        print_md(markdown(res))
        return res
    if cmd == "registration":
        from .registration import evaluate_registration

        return evaluate_registration(args.seed, progress=progress)
    raise ValueError(f"unknown evaluation {cmd!r}")
