#!/usr/bin/python3
"""Table of the spin-damping comparison (docs/VALIDATION.md, "Spin damping"; issue 14 item 9).

Reads the CSV of tests/validation/spin_damping_pair and prints, per state (phi, gamma0_I), one
markdown row for G' and one for G'':
  - the implicit kick's mean and its seed scatter (standard deviation over seeds),
  - the paired difference explicit - implicit measured from the same prepared state (mean and
    standard deviation over seeds, the mean in units of its standard error, |mean| in units of
    the implicit kick's seed scatter, and the largest |difference| relative to the value),
  - the fully explicit scheme (prepared and measured with the explicit kick: other packings, so
    an unpaired comparison): its mean and scatter, and the difference of the means in units of
    the standard error of that difference.

    /usr/bin/python3 tests/validation/spin_damping_summary.py docs/data/spin_damping_n256.csv
"""
import collections
import csv
import math
import statistics
import sys


def mean_sd(xs):
    if not xs:
        return float("nan"), float("nan")
    return statistics.mean(xs), (statistics.stdev(xs) if len(xs) > 1 else 0.0)


def main(path):
    with open(path) as f:
        rows = [r for r in csv.DictReader(f)]
    failed = [r for r in rows if r["status"] != "ok"]
    by = collections.defaultdict(dict)  # (phi, gamma0) -> {(prep, osc): {seed: row}}
    for r in rows:
        if r["status"] != "ok":
            continue
        by[(float(r["phi"]), float(r["gamma0_initial"]))].setdefault((r["prep_damping"], r["osc_damping"]), {})[
            int(r["seed"])
        ] = r
    print("| φ | γ0_I | modulus | implicit: mean ± sd (seeds) | paired explicit − implicit: mean ± sd | mean / its stderr "
          "| \\|mean\\| / seed sd | max \\|diff\\|/value "
          "| fully explicit: mean ± sd (seeds) | (explicit − implicit) / stderr |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for (phi, g0) in sorted(by):
        d = by[(phi, g0)]
        ii, ie, ee = d.get(("implicit", "implicit"), {}), d.get(("implicit", "explicit"), {}), d.get(("explicit", "explicit"), {})
        for col, label in (("storage_modulus", "G′"), ("loss_modulus", "G″")):
            vi = [float(ii[s][col]) for s in sorted(ii)]
            m_i, s_i = mean_sd(vi)
            paired = [float(ie[s][col]) - float(ii[s][col]) for s in sorted(ii) if s in ie]
            rel = [abs(float(ie[s][col]) - float(ii[s][col])) / abs(float(ii[s][col])) for s in sorted(ii)
                   if s in ie and float(ii[s][col]) != 0]
            m_p, s_p = mean_sd(paired)
            t_p = m_p / (s_p / math.sqrt(len(paired))) if len(paired) > 1 and s_p > 0 else float("nan")
            r_p = abs(m_p) / s_i if s_i > 0 else float("nan")
            ve = [float(ee[s][col]) for s in sorted(ee)]
            m_e, s_e = mean_sd(ve)
            se = math.sqrt((s_i ** 2 / len(vi) if vi else 0) + (s_e ** 2 / len(ve) if ve else 0))
            z = (m_e - m_i) / se if se > 0 else float("nan")
            print(f"| {phi:.3f} | {g0:g} | {label} | {m_i:.4g} ± {s_i:.2g} ({len(vi)}) | {m_p:.2g} ± {s_p:.2g} | {t_p:+.1f} | {r_p:.2f} | "
                  f"{max(rel) if rel else float('nan'):.1e} | {m_e:.4g} ± {s_e:.2g} ({len(ve)}) | {z:+.1f} |")
    print(f"\nruns that failed (numerical error): {len(failed)}"
          + "".join(f"\n  seed {r['seed']} phi {r['phi']} gamma0 {r['gamma0_initial']} {r['prep_damping']}/{r['osc_damping']}"
                    for r in failed))


if __name__ == "__main__":
    main(sys.argv[1])
