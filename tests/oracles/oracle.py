"""Independent references for tandem's tests: numpy, scipy and scikit-learn.

Usage: oracle.py IN.json OUT.json, where IN holds {"op": NAME, ...}. Run by Debian's
/usr/bin/python3; a missing module is an error, never a skip.
"""
import json
import os
import sys

import numpy as np
import scipy.stats
import sklearn.cluster


def meanshift(req):
    x = np.asarray(req["points"], dtype=np.float64)
    bandwidth = req.get("bandwidth")
    estimated = float(sklearn.cluster.estimate_bandwidth(x, quantile=req.get("quantile", 0.3)))
    model = sklearn.cluster.MeanShift(
        bandwidth=bandwidth if bandwidth is not None else estimated,
        bin_seeding=req["bin_seeding"],
        min_bin_freq=req.get("min_bin_freq", 1),
    ).fit(x)
    centers = model.cluster_centers_
    radius90 = []
    support = []
    for c in range(len(centers)):
        members = x[model.labels_ == c]
        support.append(int(len(members)))
        radius90.append(float(np.percentile(np.linalg.norm(members - centers[c], axis=1), 90))
                        if len(members) else 0.0)
    return {
        "estimated_bandwidth": estimated,
        "radius90": radius90,
        "support": support,
        "centers": model.cluster_centers_.tolist(),
        "labels": model.labels_.tolist(),
        "n_iter": int(model.n_iter_),
    }


def bin_seeds(req):
    x = np.asarray(req["points"], dtype=np.float64)
    seeds = sklearn.cluster.get_bin_seeds(x, req["bin_size"], req["min_bin_freq"])
    return {"seeds": np.asarray(seeds, dtype=np.float64).tolist()}


def jerk(req):
    t = np.asarray(req["t"], dtype=np.float64)
    x = np.asarray(req["x"], dtype=np.float64)
    j = np.gradient(np.gradient(np.gradient(x, t, axis=0), t, axis=0), t, axis=0)
    return {"jerk": np.linalg.norm(j, axis=1)[3:-3].tolist()}


def kde(req):
    k = scipy.stats.gaussian_kde(np.asarray(req["samples"], dtype=np.float64))
    return {"density": k(np.asarray(req["points"], dtype=np.float64)).tolist(),
            "factor": float(k.factor)}


def statistics(req):
    v = np.asarray(req["values"], dtype=np.float64)
    return {"percentiles": [float(np.percentile(v, q)) for q in req["q"]],
            "median": float(np.median(v)), "mean": float(np.mean(v)),
            "std1": float(np.std(v, ddof=1))}


def ttest_rel(req):
    out = []
    for a, b in req["pairs"]:
        r = scipy.stats.ttest_rel(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
        out.append({"t": float(r.statistic), "p": float(r.pvalue), "df": len(a) - 1})
    return {"results": out}


def binomial(req):
    """Wilson intervals of proportions and exact McNemar p-values (scipy.stats.binomtest)."""
    out = {"wilson": [], "mcnemar": []}
    for k, n in req["proportions"]:
        ci = scipy.stats.binomtest(k, n).proportion_ci(method="wilson")
        out["wilson"].append([float(ci.low), float(ci.high)])
    for b, c in req["discordant"]:
        out["mcnemar"].append(1.0 if b + c == 0 else float(scipy.stats.binomtest(min(b, c), b + c, 0.5).pvalue))
    return out


def kstest_bands(req):
    """Kolmogorov-Smirnov test of samples against the uniform distribution over disjoint bands."""
    bands = sorted((float(lo), float(hi)) for lo, hi in req["bands"])
    total = sum(hi - lo for lo, hi in bands)

    def cdf(x):
        x = np.asarray(x, dtype=np.float64)
        below = np.zeros_like(x)
        for lo, hi in bands:
            below += np.clip(x - lo, 0.0, hi - lo)
        return below / total

    r = scipy.stats.kstest(np.asarray(req["samples"], dtype=np.float64), cdf)
    return {"statistic": float(r.statistic), "p": float(r.pvalue)}


def h5_layout(req):
    import h5py
    out = {"groups": {}, "datasets": {}, "attrs": {}}
    with h5py.File(req["path"], "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out["datasets"][name] = {"dtype": obj.dtype.str if obj.dtype.kind != "O" else "object",
                                         "shape": list(obj.shape),
                                         "chunks": list(obj.chunks) if obj.chunks else None,
                                         "compression": obj.compression}
            else:
                out["groups"][name] = True
            out["attrs"][name] = {k: (v.item() if hasattr(v, "item") else v) for k, v in obj.attrs.items()}
        f.visititems(visit)
        out["attrs"]["/"] = {k: (v.item() if hasattr(v, "item") else v) for k, v in f.attrs.items()}
        out["data_attrs"] = {k: (v.item() if hasattr(v, "item") else v) for k, v in f["data"].attrs.items()}
        out["success_type"] = type(f["data/demo_0"].attrs["success"]).__name__
        out["train"] = [s.decode() for s in f["mask/train"][()]]
        out["valid"] = [s.decode() for s in f["mask/valid"][()]]
        out["eef_pos_first"] = f["data/demo_0/obs/eef_pos"][0].tolist()
        out["events"] = json.loads(f["data/demo_0/events"][()])
        out["image_std"] = {k: float(np.std(f["data/demo_0/obs"][k][()]))
                            for k in f["data/demo_0/obs"] if k.endswith("_image")}
    return out


def h5_damage(req):
    """Copies a dataset once per damage and breaks one thing in each copy's /data/demo_0 the way
    another writer could: DIR/DAMAGE.h5."""
    paths = {}
    for damage in req["damages"]:
        paths[damage] = os.path.join(req["dir"], damage + ".h5")
        damage_copy(req["source"], paths[damage], damage)
    return paths


def damage_copy(source, out, damage):
    import shutil
    import h5py
    shutil.copyfile(source, out)
    with h5py.File(out, "r+") as f:
        demo = f["data/demo_0"]

        def replace(group, name, **kwargs):
            del group[name]
            group.create_dataset(name, **kwargs)

        if damage == "success_int64":
            demo.attrs["success"] = np.int64(1)
        elif damage == "success_string":
            demo.attrs["success"] = "yes"
        elif damage == "success_array":
            demo.attrs["success"] = np.ones(64, dtype=np.int8)
        elif damage == "seed_array":
            demo.attrs["seed"] = np.arange(64, dtype=np.uint64)
        elif damage == "fps_string":
            f["data"].attrs["fps"] = "twenty"
        elif damage == "mask_2d":
            replace(f["mask"], "train", data=np.array([[b"demo_0", b"demo_1"]] * 8, dtype="S8"))
        elif damage == "mask_numbers":
            replace(f["mask"], "train", data=np.arange(3))
        elif damage == "events_2d":
            replace(demo, "events", data=np.array([[b"[]", b"[]"]] * 8, dtype="S4"))
        elif damage == "events_empty":
            replace(demo, "events", data=np.array([], dtype="S4"))
        elif damage == "actions_3":
            a = demo["actions"][()]
            replace(demo, "actions", data=a[:, :3])
        elif damage == "timestamps_huge":
            replace(demo, "timestamps", shape=(2 ** 45,), dtype="<f8", chunks=(1024,))
        elif damage == "phase_short":
            p = demo["phase"][()]
            replace(demo, "phase", data=p[:5])
        elif damage == "image_float":
            replace(demo["obs"], "scene_image", data=np.zeros((demo["timestamps"].shape[0], 4, 5, 3), dtype=np.float32))
        elif damage == "image_short":
            replace(demo["obs"], "scene_image", data=demo["obs"]["scene_image"][()][:-1])
        elif damage == "image_4_channels":
            replace(demo["obs"], "scene_image", data=np.zeros((demo["timestamps"].shape[0], 4, 5, 4), dtype=np.uint8))
        else:
            raise ValueError("unknown damage " + damage)


def diffusion_schedule(req):
    """diffusers' betas_for_alpha_bar (squaredcos_cap_v2) and DDIMScheduler.set_timesteps
    ("leading" spacing, steps_offset 0), written out with numpy."""
    import math
    t = req["train_steps"]

    def alpha_bar(s):
        return math.cos((s + 0.008) / 1.008 * math.pi / 2) ** 2

    betas = np.array([min(1 - alpha_bar((i + 1) / t) / alpha_bar(i / t), 0.999) for i in range(t)])
    ratio = t // req["inference_steps"]
    timesteps = (np.arange(0, req["inference_steps"]) * ratio).round()[::-1].astype(np.int64)
    return {"betas": betas.tolist(), "alphas_cumprod": np.cumprod(1.0 - betas).tolist(),
            "timesteps": timesteps.tolist()}


def normalizer(req):
    x = np.asarray(req["samples"], dtype=np.float64)
    return {"mean": x.mean(0).tolist(), "std": x.std(0).tolist(),
            "q01": np.percentile(x, 1, axis=0).tolist(), "q99": np.percentile(x, 99, axis=0).tolist()}


def visual_encoder(req):
    """Diffusion Policy's image encoder written from its recipe (robomimic's ResNet18Conv with
    BatchNorm swapped for GroupNorm(C // 16, C), SpatialSoftmax with a numpy meshgrid, Linear +
    ReLU) in python3-torch, run in eval mode (torchvision-style centre crop) on the given weights."""
    import torch
    import torch.nn.functional as F
    p = {k: torch.tensor(v["data"], dtype=torch.float32).reshape(v["shape"])
         for k, v in req["parameters"].items()}
    x = torch.tensor(req["images"], dtype=torch.float32).reshape(req["images_shape"])
    ch, cw = req["crop"]
    if ch > 0:
        h, w = x.shape[2], x.shape[3]
        top, left = int(round((h - ch) / 2.0)), int(round((w - cw) / 2.0))
        x = x[:, :, top:top + ch, left:left + cw]

    def gn(t, name):
        return F.group_norm(t, t.shape[1] // 16, p[name + ".weight"], p[name + ".bias"], 1e-5)

    x = F.relu(gn(F.conv2d(x, p["stem.weight"], stride=2, padding=3), "stem_norm"))
    x = F.max_pool2d(x, 3, 2, 1)
    for stage, blocks in enumerate(req["blocks"]):
        for b in range(blocks):
            n = "stage%d_block%d" % (stage, b)
            stride = 2 if stage > 0 and b == 0 else 1
            identity = x
            if n + "_downsample.weight" in p:
                identity = gn(F.conv2d(x, p[n + "_downsample.weight"], stride=stride), n + "_downsample_norm")
            y = F.relu(gn(F.conv2d(x, p[n + "_conv1.weight"], stride=stride, padding=1), n + "_norm1"))
            y = gn(F.conv2d(y, p[n + "_conv2.weight"], padding=1), n + "_norm2")
            x = F.relu(y + identity)
    maps = F.conv2d(x, p["keypoint_maps.weight"], p["keypoint_maps.bias"])
    n_img, k, h, w = maps.shape
    pos_x, pos_y = np.meshgrid(np.linspace(-1.0, 1.0, w), np.linspace(-1.0, 1.0, h))
    pos_x = torch.tensor(pos_x.reshape(1, h * w), dtype=torch.float32)
    pos_y = torch.tensor(pos_y.reshape(1, h * w), dtype=torch.float32)
    attention = F.softmax(maps.reshape(-1, h * w), dim=-1)
    keypoints = torch.cat([(pos_x * attention).sum(1, keepdim=True),
                           (pos_y * attention).sum(1, keepdim=True)], 1).reshape(n_img, 2 * k)
    features = F.relu(F.linear(keypoints, p["projection.weight"], p["projection.bias"]))
    return {"keypoints": keypoints.reshape(-1).tolist(), "features": features.reshape(-1).tolist()}


def rtc_prefix_weights(start, end, total, schedule):
    """LeRobot's RTCProcessor.get_prefix_weights (linspace form)."""
    start = min(start, end)
    if schedule == "zeros":
        w = np.ones(start)
    elif schedule == "ones":
        w = np.ones(end)
    else:
        lin = np.linspace(1.0, 0.0, end - start + 2)[1:-1]
        if schedule == "exp":
            lin = lin * np.expm1(lin) / (np.e - 1.0)
        w = np.concatenate([np.ones(start), lin])
    out = np.zeros(total)
    out[: len(w)] = w
    return out


def rtc_flow(req):
    """LeRobot's guided flow denoising (pi0 time: t = 1 noise, identity Jacobian) for a linear
    velocity field v(x, t) = A x + b t, in normalised space."""
    x = np.array(req["x"], dtype=float)
    a = np.array(req["A"], dtype=float)
    b = np.array(req["b"], dtype=float)
    y = np.array(req["target"], dtype=float)
    horizon, dim = req["horizon"], req["dim"]
    n = req["steps"]
    beta = req["max_guidance"]
    w_steps = rtc_prefix_weights(req["start"], req["end"], horizon, req["schedule"])
    weights = np.repeat(w_steps, dim)
    dt = -1.0 / n
    t = 1.0
    for _ in range(n):
        v = a @ x + b * t
        x1 = x - t * v
        err = (y - x1) * weights
        tau = np.float64(1.0 - t)
        inv_r2 = (tau ** 2 + (1 - tau) ** 2) / ((1 - tau) ** 2)
        with np.errstate(divide="ignore"):
            c = np.nan_to_num((1 - tau) / tau, posinf=beta)
        w = min(c * inv_r2, beta)
        x = x + dt * (v - w * err)
        t = t + dt
    return {"x": x.tolist(), "weights": w_steps.tolist()}


def bid(req):
    """Bidirectional Decoding's selection (bid_diffusion sampler/multi.py), the negative term
    taken per strong candidate."""
    strong = np.array(req["strong"], dtype=float)  # N x H x D
    weak = np.array(req["weak"], dtype=float) if req["weak"] else None
    prior = np.array(req["prior"], dtype=float) if req["prior"] else None
    n = strong.shape[0]
    decay = req["decay"]

    def dist(a, b):
        return np.linalg.norm(a - b, axis=-1).mean(-1)

    if prior is None:
        keep = n
        lb = np.zeros(n)
        lw = np.zeros(len(weak)) if weak is not None else None
    else:
        keep = max(1, n // req["modes"])
        c = min(prior.shape[0], strong.shape[1])
        w = decay ** np.arange(c)
        w = w / w.sum()
        lb = (np.linalg.norm(strong[:, :c] - prior[None, :c], axis=-1) * w).sum(-1)
        lw = (np.linalg.norm(weak[:, :c] - prior[None, :c], axis=-1) * w).sum(-1) if weak is not None else None
    kept = np.argsort(lb, kind="stable")[:keep]
    k = keep // 2
    s = strong[kept]
    pos = np.zeros(keep)
    neg = np.zeros(keep)
    if k > 0:
        d = dist(s[:, None], s[None, :])
        pos = np.sort(d, axis=1)[:, 1:k + 1].mean(1)
        if weak is not None:
            wk = weak[np.argsort(lw, kind="stable")[:keep]]
            dn = dist(s[:, None], wk[None, :])
            neg = np.sort(dn, axis=1)[:, :k].mean(1)
    loss = lb[kept] + pos - neg
    if req.get("reward"):  # tandem's basin criterion
        r = np.array(req["reward"], dtype=float)[kept]
        loss = loss + req["basin_weight"] * (max(r.max(), 0.0) - r)
    return {"chosen": int(kept[np.argmin(loss)]), "backward": lb.tolist(), "loss": loss.tolist()}


def survival(req):
    """Kaplan-Meier of sample a and the log-rank test of a against b (textbook formulas, the
    p-value from scipy's chi-square)."""
    def arrays(x):
        return np.array([t for t, _ in x], dtype=float), np.array([e for _, e in x], dtype=bool)

    ta, ea = arrays(req["a"])
    tb, eb = arrays(req["b"])
    times = np.unique(np.concatenate([ta[ea], tb[eb]]))
    km_t = np.unique(ta[ea])
    at_risk = np.array([(ta >= t).sum() for t in km_t])
    deaths = np.array([((ta == t) & ea).sum() for t in km_t])
    km = np.cumprod(1.0 - deaths / at_risk)
    na = np.array([(ta >= t).sum() for t in times], dtype=float)
    nb = np.array([(tb >= t).sum() for t in times], dtype=float)
    da = np.array([((ta == t) & ea).sum() for t in times], dtype=float)
    db = np.array([((tb == t) & eb).sum() for t in times], dtype=float)
    n, d = na + nb, da + db
    var = np.where(n > 1, d * (na / n) * (nb / n) * (n - d) / np.maximum(n - 1, 1), 0.0)
    chi2 = (da - d * na / n).sum() ** 2 / var.sum()
    return {"times": km_t.tolist(), "survival": km.tolist(), "chi2": float(chi2),
            "p": float(scipy.stats.chi2.sf(chi2, 1))}


OPS = {"visual_encoder": visual_encoder, "diffusion_schedule": diffusion_schedule, "normalizer": normalizer, "h5_layout": h5_layout,
       "h5_damage": h5_damage, "meanshift": meanshift, "bin_seeds": bin_seeds, "jerk": jerk, "kde": kde,
       "statistics": statistics, "ttest_rel": ttest_rel, "kstest_bands": kstest_bands, "binomial": binomial,
       "rtc_flow": rtc_flow, "bid": bid, "survival": survival}

if __name__ == "__main__":
    with open(sys.argv[1]) as f:
        request = json.load(f)
    result = OPS[request["op"]](request)
    with open(sys.argv[2], "w") as f:
        json.dump(result, f)
