"""Evaluate training checkpoints under a named protocol and print rows like the paper's Tables 4 / 5.

Protocols: mesh ``3dpw-official`` / ``h36m-14`` (see :mod:`trumans_vision.metrics`); contact ``deco`` /
``bstro`` (the empty-set semantics of :func:`~trumans_vision.metrics.contact_prf`). Geodesic errors use
one of :data:`trumans_vision.contact.geodesic.METHODS`, printed in the table's column headers:
``geodesic`` (argument), else ``"matrix"`` when ``geodesic_matrix`` is given, else the recipe's
``eval.geodesic``, else ``"edges"``. ``"auto"`` (the contact recipes' default) resolves to
``"matrix"`` on SMPL when the body-model folder holds ``smpl_neutral_geodesic_dist.npy``
(:func:`~trumans_vision.contact.geodesic.find_distance_matrix`), else to ``"exact"``; the result's
``geodesic_source`` and the table's note say which matrix or mesh was used. The paper's Table 5
numbers (BSTRO on RICH, DECO on DAMON) come from that SMPL matrix (``"matrix"``, SMPL topology only);
on SMPL-X, ``"exact"`` (exact surface geodesics) is the like-for-like measure, ``"edges"`` reads 6-8% longer.

Mesh numbers pose predicted and GT parameters with :class:`trumans_vision.body.BodyModel` (GT with its
gender, predictions neutral, both without translation) and are root-relative; frames count when
``has_body`` (and, for ``3dpw-official``, ``has_keypoints2d``: nonzero poses2d) holds.

Averaging: every metric is the mean over the samples that count (per sample, DECO's convention and
the papers' "mean over frames"). Contact samples with an empty side are counted (``empty_prediction``,
``empty_gt``) and the table says what their columns mean: an empty prediction scores precision 1 (DECO)
/ 0 (BSTRO), recall 0, and DECO's geodesic FP error then takes every vertex as predicted, so it reads
tens of centimetres beside a recall of 0. Contact metrics also come as ``<metric>_batch_mean``: the mean of
per-batch means, as BSTRO's script averages, which depends on the batch size.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from trumans_vision._checks import UsageError, check_choice

__all__ = ["evaluate", "format_table", "resolve_geodesic", "PROTOCOL_TASK", "DEFAULT_LOADERS", "GEODESIC_CHOICES"]

PROTOCOL_TASK = {"3dpw-official": "mesh", "h36m-14": "mesh", "deco": "contact", "bstro": "contact"}
DEFAULT_LOADERS = {"3dpw": "PW3D", "rich": "RICH", "damon": "DAMON", "trumans": "TrumansFrames"}
_COLUMNS = {
    "mesh": [("mpve", "MPVE (mm) ↓", 1), ("mpjpe", "MPJPE (mm) ↓", 1), ("pa_mpjpe", "PA-MPJPE (mm) ↓", 1)],
    "contact": [("precision", "Precision ↑", 3), ("recall", "Recall ↑", 3), ("f1", "F1 ↑", 3),
                ("geo_fp_cm", "FP geo. {g} (cm) ↓", 2), ("geo_fn_cm", "FN geo. {g} (cm) ↓", 2)],
}
GEODESIC_NOTES = {
    "edges": "geodesic = shortest paths along mesh edges (reads 6-8% longer than the surface; not the paper's)",
    "exact": "geodesic = exact surface geodesics on the model mesh (the paper used the RICH SMPL matrix)",
    "matrix": "geodesic = the given (V, V) matrix (the RICH / DECO SMPL matrix: the paper's numbers)",
}


GEODESIC_CHOICES = ("auto", "edges", "exact", "matrix")  # recipe eval.geodesic / eval --geodesic


def resolve_geodesic(method: str | None, body_model: str, geodesic_matrix=None, model_path=None):
    """``(method, matrix)`` for a requested geodesic method: ``None`` -> ``"matrix"`` with a given matrix
    (else ``"edges"``); ``"auto"`` -> ``"matrix"`` with the given matrix or, on SMPL, the
    ``smpl_neutral_geodesic_dist.npy`` found in the body-model folder (``model_path``, then
    ``$TRUMANS_VISION_BODY_MODELS``), else ``"exact"``. ``matrix``: the given one, the found path, or None."""
    from trumans_vision.contact.geodesic import find_distance_matrix

    if method is None:
        method = "matrix" if geodesic_matrix is not None else "edges"
    check_choice("geodesic", method, GEODESIC_CHOICES)
    if method != "auto":
        return method, geodesic_matrix
    if geodesic_matrix is not None:
        return "matrix", geodesic_matrix
    found = find_distance_matrix(model_path) if body_model == "smpl" else None
    return ("matrix", found) if found is not None else ("exact", None)


_AVERAGING = {
    "mesh": "(mean over the frames that count, per sample)",
    "contact": "(mean over samples, per sample; the mean of per-batch means is in --json as <metric>_batch_mean)",
}


def _dataset_spec(recipe: dict, name: str, split: str) -> dict:
    if name in recipe["datasets"]:
        spec = dict(recipe["datasets"][name])
    elif name in DEFAULT_LOADERS:
        spec = {"loader": DEFAULT_LOADERS[name], "args": {"body_model": recipe["body_model"]}}
    else:
        raise UsageError(f"dataset: {name!r} is neither in the checkpoint's recipe nor one of "
                         f"{', '.join(DEFAULT_LOADERS)}")
    spec["split"] = split if (split is not None and spec.get("loader") != "TrumansFrames") else spec.get("split")
    return spec


def _pose(bm, params: dict) -> tuple[torch.Tensor, torch.Tensor]:
    out = bm({k: v.float() for k, v in params.items() if k != "transl"})
    return out.vertices, out.joints


def evaluate(checkpoint: str | Path | dict, *, dataset: str, protocol: str | None = None, split: str = "test",
             roots=None, dataset_obj=None, batch_size: int | None = None, limit: int | None = None,
             regressor=None, geodesic_matrix=None, geodesic: str | None = None, model_path=None,
             device: str | None = None, num_workers: int = 0, progress: bool = True) -> dict:
    """Run ``checkpoint`` over ``dataset`` (a name; ``dataset_obj`` overrides the loader) -> a dict with
    ``title``, ``task``, ``protocol``, ``n`` (samples counted), ``geodesic`` (contact: the method used)
    and the mean of every metric (per sample; contact also ``*_batch_mean``). ``checkpoint``: a path, or a
    checkpoint dict as :func:`train` writes. ``model_path``: body-model file or folder for the loader and
    posing."""
    from tqdm.auto import tqdm

    from trumans_vision.train.contract import BUILTIN_NAMES, build_model, check_predictions
    from trumans_vision.train.data import make_dataset
    from trumans_vision.train.loop import load_checkpoint, make_body_model, to_device

    ckpt = checkpoint if isinstance(checkpoint, dict) else load_checkpoint(checkpoint)
    recipe = ckpt["recipe"]
    task, bmodel = recipe["task"], recipe["body_model"]
    protocol = protocol or recipe["eval"].get("protocol")
    check_choice("protocol", protocol, tuple(PROTOCOL_TASK))
    if PROTOCOL_TASK[protocol] != task:
        raise UsageError(f"protocol {protocol} is for {PROTOCOL_TASK[protocol]} models; {checkpoint} is a {task} model")
    if protocol == "3dpw-official" and bmodel != "smpl":
        raise UsageError(f"protocol 3dpw-official needs SMPL joints; {checkpoint} predicts {bmodel}")
    dev = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
    if dataset_obj is None:
        dataset_obj = make_dataset(recipe, dataset, _dataset_spec(recipe, dataset, split), roots=roots,
                                   model_path=model_path)
    n_total = len(dataset_obj) if limit is None else min(limit, len(dataset_obj))
    subset = torch.utils.data.Subset(dataset_obj, range(n_total))
    loader = torch.utils.data.DataLoader(subset, batch_size=batch_size or recipe["eval"].get("batch_size", 32),
                                         shuffle=False, num_workers=num_workers)
    margs = dict(recipe["model"].get("args") or {})
    mname = recipe["model"].get("name")
    if mname in BUILTIN_NAMES:
        margs.pop("backbone_weights", None)  # the checkpoint holds every weight
    model = build_model(task, bmodel, mname, **margs).to(dev)
    model.load_state_dict(ckpt["model"])
    model.eval()

    per: dict[str, list] = {}
    batch_means: dict[str, list] = {}
    counts = {"empty_prediction": 0, "empty_gt": 0}  # contact: samples with an empty side (see format_table)
    bms: dict[str, object] = {}
    faces = rest = method = source = None
    if task == "contact":
        from trumans_vision.contact.geodesic import load_distance_matrix
        from trumans_vision.sample import NUM_VERTICES

        asked = geodesic or ("matrix" if geodesic_matrix is not None else recipe["eval"].get("geodesic", "edges"))
        method, geodesic_matrix = resolve_geodesic(asked, bmodel, geodesic_matrix, model_path)
        if method == "matrix":
            if geodesic_matrix is None:
                raise UsageError("geodesic 'matrix' needs a (V, V) matrix file (--geodesic-matrix, e.g. the RICH / "
                                 "DECO smpl_neutral_geodesic_dist.npy); or use --geodesic exact")
            source = str(geodesic_matrix) if isinstance(geodesic_matrix, (str, Path)) else "the given (V, V) matrix"
            if isinstance(geodesic_matrix, (str, Path)):
                geodesic_matrix = load_distance_matrix(geodesic_matrix)
            if geodesic_matrix.shape[0] != NUM_VERTICES[bmodel]:
                raise UsageError(f"geodesic matrix: {geodesic_matrix.shape[0]} vertices, but {checkpoint} predicts "
                                 f"{bmodel} ({NUM_VERTICES[bmodel]} vertices); use --geodesic exact")
        else:
            if geodesic_matrix is not None:
                raise UsageError(f"geodesic {method!r} takes no geodesic matrix (that is method 'matrix')")
            bm = make_body_model(bmodel, "cpu", model_path=model_path)
            if bm is None:
                raise UsageError("contact evaluation needs trumans_vision.body for the mesh (or --geodesic-matrix)")
            faces = bm.faces.cpu().numpy()
            rest = _rest_vertices(bm, bmodel)
            source = f"the {bmodel} mesh of {bm.model_file}"
    for batch in tqdm(loader, disable=not progress, desc=f"eval {recipe['name']} on {dataset}", unit="batch"):
        batch = to_device(batch, dev)
        with torch.no_grad():
            out = model(batch)
        check_predictions(out, task, bmodel, len(batch["has_body"]), mname)
        if task == "contact":
            from trumans_vision.metrics import contact_prf, geodesic_errors

            keep = (batch["has_contact"] & batch["contact_valid"]).cpu().numpy()
            if not keep.any():
                continue
            prob = out["contact"].float().cpu().numpy()[keep]
            gt = batch["contact"].float().cpu().numpy()[keep]
            prf = contact_prf(prob, gt, semantics=protocol)
            counts["empty_prediction"] += int((prob < 0.5).all(1).sum())  # no vertex predicted in contact
            counts["empty_gt"] += int((gt < 0.5).all(1).sum())
            if method == "matrix":
                fp, fn = geodesic_errors(prob, gt, matrix=geodesic_matrix)
            else:
                fp, fn = geodesic_errors(prob, gt, faces=faces, vertices=rest, method=method)
            for k, v in {**prf, "geo_fp_cm": fp * 100, "geo_fn_cm": fn * 100}.items():
                per.setdefault(k, []).append(np.asarray(v))
                batch_means.setdefault(k + "_batch_mean", []).append(float(np.mean(v)))
        else:
            from trumans_vision.metrics import evaluate_mesh

            valid = batch["has_body"]
            if protocol == "3dpw-official":
                valid = valid & batch["has_keypoints2d"]
            valid = valid.cpu().numpy()
            if not valid.any():
                continue
            if "neutral" not in bms:
                bms["neutral"] = make_body_model(bmodel, dev, model_path=model_path)
                if bms["neutral"] is None:
                    raise UsageError("mesh evaluation needs trumans_vision.body.BodyModel")
            pred = {k: out["body"][k] for k in ("global_orient", "body_pose", "betas")}
            pv, pj = _pose(bms["neutral"], pred)
            gv, gj = torch.zeros_like(pv), torch.zeros_like(pj)
            genders = np.asarray(batch["body"]["gender"])
            for g in np.unique(genders):
                if g not in bms:
                    bms[g] = make_body_model(bmodel, dev, gender=str(g), model_path=model_path)
                idx = torch.as_tensor(np.flatnonzero(genders == g), device=dev)
                sel = {k: batch["body"][k][idx] for k in ("global_orient", "body_pose", "betas")}
                gv[idx], gj[idx] = _pose(bms[g], sel)
            res = evaluate_mesh(protocol, pred_vertices=pv.cpu(), gt_vertices=gv.cpu(), pred_joints=pj.cpu(),
                                gt_joints=gj.cpu(), regressor=regressor, valid=valid)
            for k, v in res.items():
                per.setdefault(k, []).append(v)
    merged = {k: np.concatenate(v) for k, v in per.items()}
    n = len(next(iter(merged.values()))) if merged else 0
    result = {"title": recipe.get("title") or recipe["name"], "recipe": recipe["name"], "task": task,
              "protocol": protocol, "dataset": dataset, "split": split, "n": n, "step": int(ckpt["step"])}
    if method is not None:
        result["geodesic"] = method
        result["geodesic_source"] = source
        result.update(counts)
    result.update({k: float(v.mean()) for k, v in merged.items()})
    result.update({k: float(np.mean(v)) for k, v in batch_means.items()})
    return result


def _rest_vertices(bm, body_model: str) -> np.ndarray:
    from trumans_vision.sample import BODY_SHAPES

    zeros = {k: torch.zeros(1, *s) for k, s in BODY_SHAPES[body_model].items()}
    return bm(zeros).vertices[0].detach().cpu().numpy()


def format_table(results: list[dict]) -> str:
    """Rows laid out like Table 4 (mesh: MPVE, MPJPE, PA-MPJPE) or Table 5 (contact: P, R, F1, geodesic
    FP / FN errors in cm); one row per checkpoint, one task and protocol per table."""
    if not results:
        raise UsageError("format_table: no results")
    tasks = {(r["task"], r["protocol"], r["dataset"], r["split"]) for r in results}
    if len(tasks) != 1:
        raise UsageError(f"format_table: one task, protocol and dataset per table, got {sorted(tasks)}")
    task, protocol, dataset, split = tasks.pop()
    methods = {r.get("geodesic", "edges") for r in results} if task == "contact" else set()
    if len(methods) > 1:
        raise UsageError(f"format_table: one geodesic method per table, got {sorted(methods)}")
    geo = methods.pop() if methods else ""
    cols = [(k, h.replace("{g}", geo), d) for k, h, d in _COLUMNS[task]]
    titles = [r["title"] for r in results]
    results = [dict(r, title=f"{r['title']} @ step {r['step']}") if titles.count(r["title"]) > 1 and "step" in r
               else r for r in results]
    label_w = max(len("Training data"), *(len(r["title"]) for r in results))
    widths = [max(len(h), 8) for _, h, _ in cols]
    number = "Table 4" if task == "mesh" else "Table 5"
    lines = [f"{number} layout: {task} estimation on {dataset} ({split}), protocol {protocol}",
             "  ".join(["Training data".ljust(label_w)] + [h.rjust(w) for (_, h, _), w in zip(cols, widths)])
             + "  frames"]
    lines.append("-" * len(lines[1]))
    for r in results:
        cells = [(f"{r[k]:.{d}f}" if k in r else "-").rjust(w) for (k, _, d), w in zip(cols, widths)]
        lines.append("  ".join([r["title"].ljust(label_w)] + cells) + f"  {r['n']:>6d}")
    lines.append(_AVERAGING[task])
    if geo:
        sources = sorted({str(r["geodesic_source"]) for r in results if r.get("geodesic_source")})
        lines.append(GEODESIC_NOTES[geo] + (f"; from {', '.join(sources)}" if sources else ""))
    for r in results:
        lines += _empty_side_notes(r, protocol, len(results) > 1)
    return "\n".join(lines)


def _empty_side_notes(r: dict, protocol: str, name_row: bool) -> list[str]:
    """What the contact columns mean for samples with no predicted (or no GT) contact vertex."""
    out, who = [], f"{r['title']}: " if name_row else ""
    if r.get("empty_prediction"):
        pr = "precision 1, recall 0 (DECO's rule)" if protocol == "deco" else "precision 0, recall 0 (BSTRO's rule)"
        out.append(f"{who}{r['empty_prediction']} of {r['n']} samples have an empty prediction (no vertex >= 0.5): "
                   f"{pr}, F1 0, and their FP geo. is the mean distance of every vertex to the GT contact (DECO's "
                   "error for an empty prediction), so it is large while recall is 0")
    if r.get("empty_gt"):
        pr = "precision 0, recall 1 (DECO's rule)" if protocol == "deco" else "precision 0, recall 0 (BSTRO's rule)"
        out.append(f"{who}{r['empty_gt']} of {r['n']} samples have no GT contact: {pr}, and their FN geo. is the "
                   "mean distance of every vertex to the predicted contact")
    return out
