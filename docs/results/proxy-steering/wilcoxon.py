import csv, os, sys
from scipy.stats import wilcoxon
base = sys.argv[1] if len(sys.argv) > 1 else "docs/results/proxy-steering"
def load(d, cond):
    out = {}
    for r in csv.DictReader(open(os.path.join(base, d, "trials.csv"))):
        if r["condition"] == cond:
            out[(int(r["t_exec"]), int(r["seed"]))] = (float(r["drift_m"]), int(r["false_commitments"]))
    return out
served = load("served", "speed"); fk = load("in-process", "speed+steer+pull"); plain = load("in-process", "speed")
for n in (4, 8, 16):
    px = load(f"proxy-{n}", "speed")
    for t in (12, 16):
        keys = sorted(k for k in px if k[0] == t)
        for name, ref in (("served", served), ("fk16", fk)):
            a = [px[k][0] for k in keys]; b = [ref[k][0] for k in keys]
            try:
                p = wilcoxon(a, b).pvalue
            except ValueError:
                p = float("nan")
            fa = [px[k][1] for k in keys]; fb = [ref[k][1] for k in keys]
            try:
                pf = wilcoxon(fa, fb).pvalue
            except ValueError:
                pf = float("nan")
            print(f"N={n} T_a {t} vs {name}: drift {sum(a)/len(a):.2f} vs {sum(b)/len(b):.2f} p={p:.3g}; FC {sum(fa)/len(fa):.2f} vs {sum(fb)/len(fb):.2f} p={pf:.3g}")
keys = sorted(served)
for t in (12, 16):
    ks = [k for k in keys if k[0] == t]
    a=[served[k][0] for k in ks]; b=[plain[k][0] for k in ks]
    print(f"served vs in-process unsteered T_a {t}: drift {sum(a)/len(a):.2f} vs {sum(b)/len(b):.2f} p={wilcoxon(a,b).pvalue:.3g}")
