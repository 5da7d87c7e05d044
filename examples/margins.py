"""Margins of RAC-AFC on the packaged robot for three estimated inertias IN: the paper's, tuned, certified.

The certified IN is mm_pin's design (:func:`mm_pin.design.afc_inertia`): the estimator loop
contracts at every joint configuration of the URDF's box, with the default payload range.
Each law is linearised on the paper's circle (1 ms sampling, ideal sensors) and analysed: the
verdict from the closed-loop poles, then, for a stable loop, the disk margin at the plant input
(all four loop gains may change at once within the disk) and the loop with the least distance
to -1, with the range of scalings of its command that keeps the loop stable. A few seconds.

    python examples/margins.py
"""

from __future__ import annotations

import mm_pin as mp
from mm_pin.design import afc_inertia


def main() -> None:
    robot = mp.MobileManipulator.from_urdf()
    reference = mp.paper_reference()
    rac = mp.TUNED_GAINS.rac  # the same task gains for all three
    inertias = {"paper": mp.PAPER_GAINS.IN, "tuned": mp.TUNED_GAINS.IN, "certified": afc_inertia(robot).IN}
    print(f"{'IN':9} {'verdict':9} {'max|z|':>9} {'disk margin':>11} {'disk GM':>8} {'disk PM':>8}  critical loop")
    for name, IN in inertias.items():
        report = mp.analyse(mp.linearise(robot, mp.RACAFC(robot, reference, rac, IN)))
        line = f"{name:9} {report.verdict:9} {report.spectral_radius:9.6f}"
        if report.stable:
            loop = report.critical_loop
            low, high = loop.gain_interval
            line += (
                f" {report.disk_margin:11.4f} {report.disk_gain_margin:7.3f}x {report.disk_phase_margin_deg:7.2f}°"
                f"  {loop.actuator}, stable for its command scaled by {low:.3g} to {high:.3g}"
            )
        else:
            line += "  (no margin of a loop that is not stable)"
        print(line)


if __name__ == "__main__":
    main()
