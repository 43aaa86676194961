"""The 22 Imazu situations sailed by the velocity-obstacle baseline (usvnav.planners.vo), each judged by
usvnav.traffic.judge: per situation and target the encounter at first risk, the rule, the CPA, the domain, and
whether the manoeuvre complied; then the totals and the time lost against the straight passage.

Usage::

    python benchmarks/imazu.py [--speed 5] [--tcpa 600] [--out docs/results/imazu_vo.md]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from usvnav.machine import measured_on
from usvnav.planners.vo import vo_route
from usvnav.traffic import IMAZU, Rules, imazu_situation, judge


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=5.0, help="own and target speed, m/s (overtaken targets half)")
    ap.add_argument("--tcpa", type=float, default=600.0, help="seconds until every ship reaches the meeting point")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    if not (args.speed > 0 and args.tcpa > 0):
        ap.error(f"--speed and --tcpa must be positive (m/s and s), got {args.speed:g} and {args.tcpa:g}")
    rules = Rules()
    lines = [
        f"# The Imazu situations, velocity-obstacle baseline ({args.speed:g} m/s, {args.tcpa:g} s to the meeting)",
        "",
        f"Domain {rules.domain_radius:g} m, risk: CPA under {rules.risk_dcpa:g} m within {rules.risk_tcpa_s:g} s, "
        f"apparent alteration {rules.apparent_deg:g} deg, stand on for "
        f"{rules.stand_on_share:g} of the time to the CPA. {measured_on()}",
        "",
        "| situation | targets | arrived | time lost | target | encounter | rule | CPA m | intruded | complies | why |",
        "|---:|---:|---|---:|---|---|---:|---:|---|---|---|",
    ]
    totals = {"arrived": 0, "clear": 0, "complies": 0}
    lost = []
    for n in IMAZU:
        s = imazu_situation(n, args.speed, args.tcpa)
        goal = (s.meet[0], 2 * s.meet[1] - s.own_start[1])
        t, xy = vo_route(s.own_start, 0.0, args.speed, goal, s.targets, rules)
        reports = judge(t, xy, s.targets, rules, initial_course_deg=0.0)
        arrived = bool(np.hypot(*(xy[-1] - np.array(goal))) <= 50.0)
        late = t[-1] / (np.hypot(goal[0] - s.own_start[0], goal[1] - s.own_start[1]) / args.speed) - 1.0
        if arrived:
            lost.append(late)
        totals["arrived"] += arrived
        totals["clear"] += not any(r.intruded for r in reports)
        totals["complies"] += all(r.complies is not False for r in reports)
        for k, r in enumerate(reports):
            first = f"| {n} | {len(reports)} | {'yes' if arrived else 'no'} | {100 * late:.1f}% |"
            head = first if k == 0 else "| | | | |"
            role = r.encounter.value if r.encounter else "none"
            lines.append(f"{head} {r.target} | {role} | {r.rule or ''} | {r.cpa:.0f} | {'yes' if r.intruded else 'no'} "
                         f"| {'' if r.complies is None else 'yes' if r.complies else 'no'} | {r.why} |")  # fmt: skip
    median = 100 * float(np.median(lost))
    lines += ["", f"Arrived {totals['arrived']}/22, no domain intrusion {totals['clear']}/22, every rule complied "
              f"with {totals['complies']}/22; median time lost {median:.1f}% (arrivals)."]  # fmt: skip
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
