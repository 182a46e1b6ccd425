"""`jdsmc tune`'s headline says tuned / paper only where both sides have a cost that means tracking: a side
that diverged, sits at the elevator limit or has no finite cost gets words, not a ratio."""

import math

from jdsmc.cli.tune import SATURATED, ratio_line


def _report(tuned: dict, paper: dict) -> dict:
    def cell(cost=1.0, n_diverged=0, sat=0.0, iae=1.0):
        return {"heldout/sign": {"cost": cost, "n_diverged": n_diverged,
                                 "metrics": {"sine": {"iae": iae, "frac_saturated": sat}, "step": {"iae": iae, "frac_saturated": 0.0}}}}

    return {"candidates": {"tuned": cell(**tuned), "paper": cell(**paper)}}


def test_a_clean_pair_gets_its_ratio():
    assert ratio_line(_report(dict(cost=0.59), dict(cost=2.12))) == "held-out cost with sign switching: tuned / paper = 0.278"


def test_a_saturated_side_gets_words_and_both_iaes_instead_of_a_ratio():
    line = ratio_line(_report(dict(cost=0.21, iae=26.3), dict(cost=48090.0, sat=0.62, iae=12.0)))
    assert "no ratio" in line and "=" not in line.split("no ratio")[1].split(";")[0]
    assert "the paper gains sit at the elevator limit 62 % of the time (cost 4.809e+04" in line
    assert "mean IAE over the commands: tuned 26.3, paper 12" in line
    assert "no ratio" not in ratio_line(_report(dict(), dict(sat=SATURATED / 2)))


def test_a_diverged_or_non_finite_side_is_named():
    line = ratio_line(_report(dict(n_diverged=3), dict(cost=math.inf)))
    assert "the tuned gains diverged in 3 held-out runs" in line and "the paper gains have no finite cost" in line
