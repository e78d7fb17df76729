"""Convert the anny (MakeHuman / mpfb2) body model into one SMPL-layout .npz.

Source: PyPI anny==0.6.2 (code Apache-2.0; mpfb2 data CC0). Read without torch.

Output frame: metres, +Y up, the body faces +Z, +X is the body's left (the SMPL convention;
MakeHuman's raw obj frame is the same up to the decimetre unit). Rest pose: the MakeHuman
base-mesh pose, an A-pose (arms ~45 degrees below horizontal), feet flat.

Shape space: `shapedirs` are the 10 leading principal components (scaled to unit variance, so
beta ~ N(0, 1) like SMPL) of anny's phenotype blend shapes over a population of adult
phenotypes sampled around the neutral one (see PHENOTYPE_SAMPLING). Posing joints, skinning
weights and regressors are described in docs/models.md.
"""
from __future__ import annotations

import gzip
import json
import pickle
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import nnls

import fetch

ANNY = ("anny", "0.6.2")
DATA = "anny/data/"
SMPL_JOINTS = [
    "Pelvis", "L_Hip", "R_Hip", "Spine1", "L_Knee", "R_Knee", "Spine2", "L_Ankle", "R_Ankle",
    "Spine3", "L_Foot", "R_Foot", "Neck", "L_Collar", "R_Collar", "Head", "L_Shoulder",
    "R_Shoulder", "L_Elbow", "R_Elbow", "L_Wrist", "R_Wrist", "L_Hand", "R_Hand",
]
SMPL_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]
# SMPL joint -> rig bone (rig.default.json) whose head defines the joint position.
JOINT_HEADS = {
    "Pelvis": "pelvis.L", "L_Hip": "upperleg01.L", "R_Hip": "upperleg01.R", "Spine1": "spine04",
    "L_Knee": "lowerleg01.L", "R_Knee": "lowerleg01.R", "Spine2": "spine02", "L_Ankle": "foot.L",
    "R_Ankle": "foot.R", "Spine3": "spine01", "L_Foot": "toe3-1.L", "R_Foot": "toe3-1.R",
    "Neck": "neck01", "L_Collar": "clavicle.L", "R_Collar": "clavicle.R", "Head": "head",
    "L_Shoulder": "upperarm01.L", "R_Shoulder": "upperarm01.R", "L_Elbow": "lowerarm01.L",
    "R_Elbow": "lowerarm01.R", "L_Wrist": "wrist.L", "R_Wrist": "wrist.R", "L_Hand": "finger3-1.L",
    "R_Hand": "finger3-1.R",
}
# Rig bone -> SMPL joint its skinning weight is folded onto; bones not listed inherit from
# their nearest listed ancestor (face, eye, tongue bones -> Head, toes -> Foot, ...).
BONE_TO_JOINT = {
    "root": "Pelvis", "spine05": "Pelvis", "pelvis.L": "Pelvis", "pelvis.R": "Pelvis",
    "spine04": "Spine1", "spine03": "Spine1", "spine02": "Spine2", "spine01": "Spine3",
    "neck01": "Neck", "head": "Head",
}
for _s in "LR":
    BONE_TO_JOINT.update({
        f"upperleg01.{_s}": f"{_s}_Hip", f"lowerleg01.{_s}": f"{_s}_Knee", f"foot.{_s}": f"{_s}_Ankle",
        f"clavicle.{_s}": f"{_s}_Collar", f"upperarm01.{_s}": f"{_s}_Shoulder",
        f"lowerarm01.{_s}": f"{_s}_Elbow", f"wrist.{_s}": f"{_s}_Wrist",
    })
    for _toe in range(1, 6):
        BONE_TO_JOINT[f"toe{_toe}-1.{_s}"] = f"{_s}_Foot"
    for _finger in range(2, 6):
        BONE_TO_JOINT[f"finger{_finger}-1.{_s}"] = f"{_s}_Hand"
# COCO-17 keypoint order and the extra foot keypoints anny ships (COCO-WholeBody feet).
COCO_17 = ["nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
           "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip",
           "left_knee", "right_knee", "left_ankle", "right_ankle"]
COCO_FEET = ["left_big_toe", "right_big_toe", "left_small_toe", "right_small_toe", "left_heel", "right_heel"]
PART_NAMES = ["skin", "shirt", "trousers", "shoes", "hair", "eyes"]
PART_COLORS = np.array([[224, 172, 140], [40, 90, 170], [50, 50, 60], [30, 25, 20], [60, 40, 25], [245, 245, 245]], np.uint8)
JOINT_PART = {"Pelvis": 2, "L_Hip": 2, "R_Hip": 2, "L_Knee": 2, "R_Knee": 2, "Spine1": 1, "Spine2": 1,
              "Spine3": 1, "L_Collar": 1, "R_Collar": 1, "L_Shoulder": 1, "R_Shoulder": 1,
              "L_Ankle": 3, "R_Ankle": 3, "L_Foot": 3, "R_Foot": 3}
# Phenotype population for the PCA (anny's parameterization, 0..1 each; race weights Dirichlet(1,1,1)):
PHENOTYPE_SAMPLING = {
    "gender": (0.0, 1.0), "age": (0.55, 0.95), "muscle": (0.15, 0.85), "weight": (0.15, 0.85),
    "height": (0.0, 1.0), "proportions": (0.0, 1.0), "cupsize": (0.2, 0.8), "firmness": (0.2, 0.8),
}
NEUTRAL = {"gender": 0.5, "age": 2.0 / 3.0, "muscle": 0.5, "weight": 0.5, "height": 0.5,
           "proportions": 0.5, "cupsize": 0.5, "firmness": 0.5,
           "african": 1 / 3, "asian": 1 / 3, "caucasian": 1 / 3}
VARIATIONS = {
    "gender": ["male", "female"], "age": ["newborn", "baby", "child", "young", "old"],
    "muscle": ["minmuscle", "averagemuscle", "maxmuscle"], "weight": ["minweight", "averageweight", "maxweight"],
    "height": ["minheight", "maxheight"], "proportions": ["idealproportions", "uncommonproportions"],
    "cupsize": ["mincup", "averagecup", "maxcup"], "firmness": ["minfirmness", "averagefirmness", "maxfirmness"],
}
ADULT_AGES = ["child", "young", "old"]  # the only age anchors with weight for age >= 1/3
N_SAMPLES = 400
N_BETAS = 10


@dataclass
class Obj:
    vertices: np.ndarray  # (19158, 3) metres
    groups: dict[str, np.ndarray]  # group -> (F, 4) 0-based quads


def read_obj(path: Path) -> Obj:
    verts: list[list[float]] = []
    groups: dict[str, list[list[int]]] = {}
    cur = "noname"
    for line in path.read_text().splitlines():
        if line.startswith("v "):
            verts.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("g "):
            cur = line.split()[1]
        elif line.startswith("f "):
            groups.setdefault(cur, []).append([int(p.split("/")[0]) - 1 for p in line.split()[1:]])
    return Obj(np.array(verts) * 0.1, {g: np.array(f, np.int64) for g, f in groups.items()})


def read_target(path: Path, n_vertices: int) -> np.ndarray:
    d = np.zeros((n_vertices, 3))
    with gzip.open(path, "rt") as f:
        text = f.read()
    rows = np.loadtxt(text.splitlines(), ndmin=2) if text.strip() else np.zeros((0, 4))
    if len(rows):
        d[rows[:, 0].astype(np.int64)] = rows[:, 1:4] * 0.1
    return d


def _interp(value: float, n: int, lo: float) -> np.ndarray:
    anchors = np.linspace(lo, 1.0, n)
    value = float(np.clip(value, anchors[0], anchors[-1]))
    w = np.zeros(n)
    k = int(np.clip(np.searchsorted(anchors, value, side="left"), 1, n - 1))
    a = (value - anchors[k - 1]) / (anchors[k] - anchors[k - 1])
    w[k - 1], w[k] = 1.0 - a, a
    return w


def variation_weights(p: dict[str, float]) -> dict[str, float]:
    """anny.models.phenotype.phenotype_blendshape_weights, per variation label."""
    out: dict[str, float] = {}
    for feat, labels in VARIATIONS.items():
        w = _interp(p[feat], len(labels), -1 / 3 if feat == "age" else 0.0)
        out.update(dict(zip(labels, w)))
    race = np.array([p["african"], p["asian"], p["caucasian"]])
    race = race / race.sum()
    out.update(dict(zip(["african", "asian", "caucasian"], race)))
    return out


def target_files(root: Path) -> list[tuple[Path, list[str]]]:
    """(target file, variation labels whose weights multiply) for every phenotype target used."""
    md = root / "targets" / "macrodetails"
    out: list[tuple[Path, list[str]]] = []
    V = VARIATIONS
    for g in V["gender"]:
        for a in ADULT_AGES:
            for m in V["muscle"]:
                for w in V["weight"]:
                    out.append((md / f"universal-{g}-{a}-{m}-{w}.target.gz", [g, a, m, w]))
                    for h in V["height"]:
                        out.append((md / "height" / f"{g}-{a}-{m}-{w}-{h}.target.gz", [g, a, m, w, h]))
                    for pr in V["proportions"]:
                        out.append((md / "proportions" / f"{g}-{a}-{m}-{w}-{pr}.target.gz", [g, a, m, w, pr]))
            for race in ["african", "asian", "caucasian"]:
                out.append((md / f"{race}-{g}-{a}.target.gz", [race, g, a]))
    for a in ADULT_AGES:
        for m in V["muscle"]:
            for w in V["weight"]:
                for c in V["cupsize"]:
                    for fi in V["firmness"]:
                        f = root / "targets" / "breast" / f"female-{a}-{m}-{w}-{c}-{fi}.target.gz"
                        if f.exists():
                            out.append((f, ["female", a, m, w, c, fi]))
    missing = [str(f) for f, _ in out if not f.exists() and "breast" not in str(f)]
    if missing:
        raise FileNotFoundError(f"anny targets missing: {missing[:3]} ...")
    return out


def target_weights(files: list[tuple[Path, list[str]]], p: dict[str, float]) -> np.ndarray:
    vw = variation_weights(p)
    return np.array([np.prod([vw[label] for label in labels]) for _, labels in files])


def sample_phenotypes(n: int, seed: int = 0) -> list[dict[str, float]]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        p = {k: float(rng.uniform(*r)) for k, r in PHENOTYPE_SAMPLING.items()}
        race = rng.dirichlet([1.0, 1.0, 1.0])
        p.update(african=float(race[0]), asian=float(race[1]), caucasian=float(race[2]))
        out.append(p)
    return out


def read_torch_tensors(path: Path) -> dict[str, np.ndarray]:
    """Minimal reader for a torch.save'd dict of float tensors (zip of a pickle + raw storages)."""
    dtypes = {"FloatStorage": np.float32, "DoubleStorage": np.float64, "LongStorage": np.int64,
              "IntStorage": np.int32, "HalfStorage": np.float16}
    with zipfile.ZipFile(path) as z:
        pkl = next(n for n in z.namelist() if n.endswith("data.pkl"))
        prefix = pkl[: -len("data.pkl")]

        class _Storage:
            def __init__(self, dtype: type, key: str) -> None:
                self.array = np.frombuffer(z.read(f"{prefix}data/{key}"), dtype=dtype)

        def rebuild(storage: _Storage, offset: int, size: tuple[int, ...], stride: tuple[int, ...], *_: object) -> np.ndarray:
            arr = storage.array
            item = arr.itemsize
            return np.lib.stride_tricks.as_strided(arr[offset:], shape=size, strides=[s * item for s in stride]).copy()

        class U(pickle.Unpickler):
            def find_class(self, module: str, name: str) -> object:
                if module == "torch._utils" and name == "_rebuild_tensor_v2":
                    return rebuild
                if module == "torch" and name in dtypes:
                    return dtypes[name]
                if module == "collections" and name == "OrderedDict":
                    return dict
                raise pickle.UnpicklingError(f"refusing to load {module}.{name}")

            def persistent_load(self, pid: tuple) -> _Storage:  # ('storage', cls, key, location, numel)
                return _Storage(pid[1], pid[2])

        with z.open(pkl) as f:
            return U(f).load()


def _nnls_regressor(cands: np.ndarray, X: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, float]:
    """Convex weights over candidate vertices reproducing `target` over all samples.
    X: (S, Vc, 3) candidate vertex positions per sample; target: (S, 3)."""
    A = X.transpose(0, 2, 1).reshape(-1, X.shape[1])  # (3S, Vc)
    b = target.reshape(-1)
    lam = 10.0 * np.sqrt(len(b))
    A2 = np.vstack([A, lam * np.ones((1, A.shape[1]))])
    b2 = np.concatenate([b, [lam]])
    w, _ = nnls(A2, b2, maxiter=5000)
    w = w / w.sum()
    rms = float(np.sqrt(np.mean((A @ w - b) ** 2)))
    out = np.zeros(cands.max() + 1)
    out[cands] = w
    return out, rms


def fit_joint_regressor(samples: np.ndarray, joints: np.ndarray, rest: np.ndarray, n_cand: int = 120) -> tuple[np.ndarray, list[float]]:
    """samples (S, V, 3) kept-vertex meshes; joints (S, 24, 3); returns (24, V) and RMS errors (m)."""
    V = samples.shape[1]
    J = np.zeros((len(SMPL_JOINTS), V))
    errs = []
    for j in range(len(SMPL_JOINTS)):
        d = np.linalg.norm(rest - joints[0, j], axis=1)
        cands = np.sort(np.argsort(d)[:n_cand])
        row, rms = _nnls_regressor(cands, samples[:, cands], joints[:, j])
        J[j, : len(row)] = row
        errs.append(rms)
    return J, errs


def _joint_head_vertices(rig: dict, groups: dict[str, np.ndarray], bone: str) -> np.ndarray:
    h = rig[bone]["head"]
    if h["strategy"] == "CUBE":
        return np.unique(groups[h["cube_name"]].reshape(-1))
    if h["strategy"] == "VERTEX":
        return np.array([h["vertex_index"]])
    if h["strategy"] == "MEAN":
        return np.array(h["vertex_indices"])
    raise ValueError(f"unknown head strategy {h['strategy']}")


def fold_weights(rig: dict, weights: dict, n_vertices: int) -> np.ndarray:
    parents = {b: v.get("parent", "") for b, v in rig.items()}

    def joint_of(bone: str) -> str:
        b = bone
        while b:
            if b in BONE_TO_JOINT:
                return BONE_TO_JOINT[b]
            b = parents.get(b, "")
        raise ValueError(f"bone {bone} has no mapped ancestor")

    W = np.zeros((n_vertices, len(SMPL_JOINTS)))
    for bone, pairs in weights["weights"].items():
        j = SMPL_JOINTS.index(joint_of(bone))
        if pairs:
            arr = np.array(pairs)
            np.add.at(W, (arr[:, 0].astype(np.int64), j), arr[:, 1])
    return W


def nudity_edit(faces: np.ndarray) -> np.ndarray:
    """anny.models.full_model.get_edited_mesh_faces (the 'anny' topology default)."""
    drop = np.r_[np.arange(1778, 1794), np.arange(8450, 8466)]
    keep = ~np.isin(faces, drop).any(axis=1)
    caps = np.array([
        [8437, 8438, 8439, 8440], [8436, 8437, 8440, 8441], [8435, 8436, 8441, 8442],
        [8434, 8435, 8442, 8443], [8449, 8434, 8443, 8444], [8448, 8449, 8444, 8445],
        [8447, 8448, 8445, 8446], [1762, 1771, 1770, 1763], [1763, 1770, 1769, 1764],
        [1764, 1769, 1768, 1765], [1765, 1768, 1767, 1766], [1762, 1777, 1772, 1771],
        [1777, 1776, 1773, 1772], [1776, 1775, 1774, 1773]])
    return np.vstack([faces[keep], caps])


def part_labels(v: np.ndarray, W: np.ndarray, J: np.ndarray, eye_mask: np.ndarray) -> np.ndarray:
    dom = W.argmax(axis=1)
    labels = np.zeros(len(v), np.int32)
    for name, part in JOINT_PART.items():
        labels[dom == SMPL_JOINTS.index(name)] = part
    head = J[SMPL_JOINTS.index("Head")]
    is_head = dom == SMPL_JOINTS.index("Head")
    rel = v - head
    hair = is_head & ((rel[:, 1] > 0.10) | ((rel[:, 1] > 0.0) & (rel[:, 2] < -0.03)))
    labels[hair] = 4
    labels[eye_mask] = 5
    return labels


def decimate(v: np.ndarray, faces: np.ndarray, key: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering on a grid (cells also split by `key`, e.g. the dominant joint).
    Returns (cluster index per vertex, new faces)."""
    g = np.floor(v / cell).astype(np.int64)
    _, cl = np.unique(np.c_[g, key], axis=0, return_inverse=True)
    cl = cl.reshape(-1)
    f = cl[faces]
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    _, first = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
    return cl, f[np.sort(first)]


def build(cache: Path, tmp: Path) -> dict[str, object]:
    src = cache / "sources" / "anny"
    with fetch.pypi_wheel(*ANNY, tmp_root=tmp) as whl:
        fetch.extract_zip(whl, [DATA + "mpfb2/3dobjs/base.obj", DATA + "mpfb2/targets/macrodetails/*",
                                DATA + "mpfb2/targets/breast/female-*", DATA + "mpfb2/rigs/standard/rig.default.json",
                                DATA + "mpfb2/rigs/standard/weights.default.json", DATA + "mpfb2/LICENSE.md",
                                DATA + "keypoints/coco.pth", "anny-*.dist-info/licenses/LICENSE"], src)
    root = src / DATA / "mpfb2"
    obj = read_obj(root / "3dobjs" / "base.obj")
    n_all = len(obj.vertices)
    rig = json.loads((root / "rigs/standard/rig.default.json").read_text())
    rig = rig.get("bones", rig)
    wjson = json.loads((root / "rigs/standard/weights.default.json").read_text())

    # topology: body + eyes, nudity edit, unreferenced vertices removed, quads -> triangles
    quads = nudity_edit(np.vstack([obj.groups["body"], obj.groups["helper-l-eye"], obj.groups["helper-r-eye"]]))
    kept = np.unique(quads)
    remap = -np.ones(n_all, np.int64)
    remap[kept] = np.arange(len(kept))
    q = remap[quads]
    tris = np.vstack([q[:, [0, 1, 2]], q[:, [0, 2, 3]]]).astype(np.int32)
    eye_vertices = np.unique(np.vstack([obj.groups["helper-l-eye"], obj.groups["helper-r-eye"]]))
    eye_mask = np.isin(kept, eye_vertices)

    # phenotype targets -> sampled population -> PCA
    files = target_files(root)
    T = np.stack([read_target(f, n_all) for f, _ in files])  # (K, n_all, 3)
    w0 = target_weights(files, NEUTRAL)
    neutral_all = obj.vertices + np.tensordot(w0, T, axes=1)
    pheno = sample_phenotypes(N_SAMPLES)
    Wt = np.stack([target_weights(files, p) for p in pheno])  # (S, K)
    head_sets = {j: _joint_head_vertices(rig, obj.groups, JOINT_HEADS[j]) for j in SMPL_JOINTS}
    Tk = T[:, kept].reshape(len(files), -1)
    D = (Wt - w0) @ Tk  # (S, 3V) deviation from neutral
    U, s, Vt = np.linalg.svd(D, full_matrices=False)
    var = s ** 2 / N_SAMPLES
    explained = float(var[:N_BETAS].sum() / var.sum())
    shapedirs = (Vt[:N_BETAS] * np.sqrt(var[:N_BETAS])[:, None]).reshape(N_BETAS, len(kept), 3).transpose(1, 2, 0)
    v_template = neutral_all[kept]

    # joints: rig head definitions evaluated on the full mesh (incl. joint cubes) per sample,
    # regressed onto surface vertices so that J = J_regressor @ vertices follows the shape
    def joints_of(full: np.ndarray) -> np.ndarray:
        return np.stack([full[head_sets[j]].mean(axis=0) for j in SMPL_JOINTS])

    n_fit = 120
    sample_full = obj.vertices[None] + np.tensordot(np.vstack([w0[None], Wt[: n_fit - 1]]), T, axes=1)
    joints = np.stack([joints_of(m) for m in sample_full])
    samples_kept = sample_full[:, kept]
    J_reg, j_err = fit_joint_regressor(samples_kept, joints, v_template)

    W = fold_weights(rig, wjson, n_all)[kept]
    W = W / W.sum(axis=1, keepdims=True)

    coco = read_torch_tensors(src / DATA / "keypoints" / "coco.pth")
    def kp_matrix(names: list[str]) -> tuple[np.ndarray, float]:
        M = np.stack([np.asarray(coco[n], np.float64) for n in names])
        lost = float(np.abs(M[:, np.setdiff1d(np.arange(n_all), kept)]).sum(axis=1).max())
        Mk = M[:, kept]
        return Mk / Mk.sum(axis=1, keepdims=True), lost
    coco_reg, coco_lost = kp_matrix(COCO_17)
    feet_reg, _ = kp_matrix(COCO_FEET)

    J0 = J_reg @ v_template
    labels = part_labels(v_template, W, J0, eye_mask)
    common = dict(kintree_table=np.array([SMPL_PARENTS, list(range(24))], np.int64),
                  joint_names=np.array(SMPL_JOINTS), part_names=np.array(PART_NAMES),
                  coco_keypoint_names=np.array(COCO_17), coco_foot_keypoint_names=np.array(COCO_FEET))
    body = cache / "body"
    body.mkdir(parents=True, exist_ok=True)
    full_path = body / "anny_smpl_layout.npz"
    np.savez_compressed(
        full_path, v_template=v_template, f=tris, shapedirs=shapedirs, J_regressor=J_reg, weights=W,
        coco_regressor=coco_reg, coco_foot_regressor=feet_reg, part_label=labels,
        vertex_colors=PART_COLORS[labels], source_vertex_index=kept.astype(np.int64), **common)

    # low-resolution variant: vertex clustering (cells split by dominant joint and part)
    cell = 0.035
    cl, lf = decimate(v_template, tris, W.argmax(axis=1) * 10 + labels, cell)
    nc = int(cl.max()) + 1
    A = np.zeros((nc, len(kept)))
    A[cl, np.arange(len(kept))] = 1.0
    A /= A.sum(axis=1, keepdims=True)
    lo_v = A @ v_template
    lo_sd = np.einsum("cv,vdk->cdk", A, shapedirs)
    lo_W = A @ W
    lo_W /= lo_W.sum(axis=1, keepdims=True)
    lo_samples = np.einsum("cv,svd->scd", A, samples_kept)
    lo_J, lo_err = fit_joint_regressor(lo_samples, joints, lo_v, n_cand=60)
    S = np.zeros((len(kept), nc))
    S[np.arange(len(kept)), cl] = 1.0
    lo_coco = coco_reg @ S
    lo_feet = feet_reg @ S
    lo_labels = np.array([np.bincount(labels[cl == c], minlength=len(PART_NAMES)).argmax() for c in range(nc)], np.int32)
    lo_path = body / "anny_smpl_layout_lowres.npz"
    np.savez_compressed(
        lo_path, v_template=lo_v, f=lf.astype(np.int32), shapedirs=lo_sd, J_regressor=lo_J, weights=lo_W,
        coco_regressor=lo_coco, coco_foot_regressor=lo_feet, part_label=lo_labels,
        vertex_colors=PART_COLORS[lo_labels], **common)
    stats = {
        "vertices": int(len(kept)), "faces": int(len(tris)), "lowres_vertices": nc, "lowres_faces": int(len(lf)),
        "betas": N_BETAS, "pca_explained_variance": explained, "phenotype_targets": len(files),
        "joint_regressor_rms_m": max(j_err), "lowres_joint_regressor_rms_m": max(lo_err),
        "coco_regressor_weight_on_removed_vertices": coco_lost,
        "height_m": float(v_template[:, 1].max() - v_template[:, 1].min()),
    }
    (body / "anny_smpl_layout.json").write_text(json.dumps(stats, indent=2) + "\n")
    return stats
