"""Training data of the placement networks, read from a `regrasp dataset generate` folder.

Owns: loading the train split into memory (via tools/dataset/load.py), the train / validation split
(validation = items whose index % 10 == 9), the per-(shape, view combination) FPS cache, the samples
of the proposal network (centred clouds, the item's distinct stable poses as centred T_c targets) and
of the classifier (posed object + support [2048, 4], stable label, per-point contact / offset targets),
with the paper's augmentations, and batching. Must not touch: networks, losses, the test split.

Views: training uses one random view (p = 0.25) or two distinct random views concatenated, then FPS to
1024 (the 10 combinations per shape are computed once and cached); validation uses views 0 and 1, as
inference does. Every random choice comes from the numpy Generator passed in.
"""

from __future__ import annotations

import hashlib
import os
import sys
import zlib
from dataclasses import dataclass, field

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "dataset"))
import preprocess  # noqa: E402
from load import Dataset, centre_offset, centred_transform, transform_points  # noqa: E402

VIEWS = 4  # views per cloud in the generator's default data (a dataset with fewer works too)


def combos(views: int = VIEWS) -> list:
    """The view combinations of a cloud: every single view, then every pair (a < b), in lexicographic order."""
    singles = [(v,) for v in range(views)]
    return singles + [(a, b) for a in range(views) for b in range(a + 1, views)]


COMBOS = combos()
EVAL_COMBO = COMBOS.index((0, 1))  # views 0 and 1 (with 4 views; TrainData.eval_combo in general)
CONTACT_RADIUS = 0.01  # a point within 1 cm of a ground-truth contact point is a contact point
OFFSET_RADIUS = 0.03  # points within 3 cm get an offset target
MAX_CONTACTS = 200


def is_validation(index: int) -> bool:
    """The validation slice of the train split: items whose index % 10 == 9."""
    return index % 10 == 9


def random_combo(rng: np.random.Generator, views: int = VIEWS) -> int:
    """Index into combos(views): one random view with p = 0.25, else two distinct random views."""
    if rng.random() < 0.25:
        return int(rng.integers(views))
    a, b = sorted(rng.choice(views, size=2, replace=False).tolist())
    return combos(views).index((a, b))


def z_rotation(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rigid(rot: np.ndarray, offset) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = rot, offset
    return t


@dataclass
class ItemRecord:
    """What training needs of one item; transforms are world-frame T (placed = T . observed object)."""

    index: int
    name: str
    object_key: str
    support_key: str
    stable_transforms: np.ndarray  # [M, 4, 4]
    candidate_transforms: np.ndarray  # [C, 4, 4]
    stable: np.ndarray  # [C] uint8
    contact: np.ndarray  # [C] uint8
    keep: np.ndarray  # [C] bool: the paper's classifier filter
    contacts_world: list = field(default_factory=list)  # per candidate [k, 3] float64, world frame


class TrainData:
    """The train split in memory: item records, train / validation item lists and the FPS cache."""

    def __init__(self, root: str, cache_dir: str | None = None, log=print):
        self.root = root
        self.dataset = Dataset(root)
        if self.dataset.manifest.get("split") != "train":
            raise ValueError(
                f"{root}: split is {self.dataset.manifest.get('split')!r}; training reads only the train split"
            )
        self.records: list[ItemRecord] = []
        raw: dict[str, np.ndarray] = {}
        for entry in self.dataset.items():
            item = self.dataset.load_item(entry["name"])
            cl, c = item.clouds, item.candidates
            keys = []
            for which in ("object", "support"):
                views = cl[f"{which}_views"]
                if views.shape[0] < 2:
                    raise ValueError(f"{item.folder}: {which}_views has {views.shape[0]} views, expected at least 2")
                self.views = min(getattr(self, "views", VIEWS), views.shape[0])
                key = f"{which}:{item.meta[which]}:{zlib.crc32(views.tobytes()):08x}"
                raw.setdefault(key, views)
                keys.append(key)
            support_in_world = cl["support_in_world"]
            contacts = []
            for i in range(c["poses"].shape[0]):
                pts = item.candidate_contacts(i).astype(np.float64)
                contacts.append(transform_points(support_in_world, pts))
            keep = (c["source"] == 1) | (c["contact"] != 0)
            self.records.append(
                ItemRecord(
                    index=int(entry["index"]),
                    name=entry["name"],
                    object_key=keys[0],
                    support_key=keys[1],
                    stable_transforms=item.transforms(item.stable["poses"]),
                    candidate_transforms=item.transforms(),
                    stable=c["stable"].copy(),
                    contact=c["contact"].copy(),
                    keep=keep,
                    contacts_world=contacts,
                )
            )
        if not self.records:
            raise ValueError(f"{root}: no complete item")
        self.eval_combo = combos(self.views).index((0, 1))
        self.clouds = self._fps_cache(raw, cache_dir, log)
        self.train_items = [r for r in self.records if not is_validation(r.index)]
        self.val_items = [r for r in self.records if is_validation(r.index)]
        if not self.val_items:  # a tiny development dataset: validate on the last item
            self.val_items = self.records[-1:]
        log(
            f"data: {root}: {len(self.records)} items ({len(self.train_items)} train, {len(self.val_items)} "
            f"validation), {len(self.clouds)} clouds"
        )

    def _fps_cache(self, raw: dict, cache_dir: str | None, log) -> dict:
        """FPS-1024 of every view combination of every cloud: {key: float32 [C, 1024, 3]} (world frame)."""
        digest = hashlib.sha256("\n".join(sorted(raw) + [str(self.views)]).encode()).hexdigest()[:16]
        path = os.path.join(cache_dir, f"fps-{digest}.npz") if cache_dir else None
        if path and os.path.isfile(path):
            with np.load(path) as z:
                cached = {k: z[k] for k in z.files}
            if set(cached) == {k.replace(":", "|") for k in raw}:
                return {k: cached[k.replace(":", "|")] for k in raw}
        out = {}
        for key, views in raw.items():
            out[key] = np.stack(
                [
                    preprocess.resample_to(np.concatenate([views[v] for v in combo]), 1024)
                    for combo in combos(self.views)
                ]
            )
        if path:
            os.makedirs(cache_dir, exist_ok=True)
            tmp = path + ".tmp.npz"
            np.savez(tmp, **{k.replace(":", "|"): v for k, v in out.items()})
            os.replace(tmp, path)
            log(f"data: wrote FPS cache {path}")
        return out

    def cloud(self, key: str, combo: int) -> tuple[np.ndarray, np.ndarray]:
        """(centred float64 [1024, 3], offset [3]) of a cached cloud."""
        pts = self.clouds[key][combo]
        offset = centre_offset(pts)
        return pts.astype(np.float64) - offset, offset


# ---------------------------------------------------------------------------------------------------
# Proposal network samples


def pick_combos(data: TrainData, rng, train: bool, given) -> tuple[int, int]:
    if given is not None:
        return given
    if train:
        return random_combo(rng, data.views), random_combo(rng, data.views)
    return data.eval_combo, data.eval_combo


def proposal_sample(data: TrainData, rec: ItemRecord, rng, train: bool, noise: float = 0.003, views=None) -> dict:
    """Centred object / support clouds and the item's distinct stable poses as centred T_c [M, 4, 4].
    Training augmentation (paper): independent z-rotations and +-5 mm offsets of object and support,
    targets T' = A_s . T_c . A_o^-1, then Gaussian point noise (3 mm). `views` forces (object, support)
    combination indices; `clean` is the object cloud before the noise (the loss uses it)."""
    co, cs = pick_combos(data, rng, train, views)
    obj, o_off = data.cloud(rec.object_key, co)
    sup, s_off = data.cloud(rec.support_key, cs)
    tc = centred_transform(rec.stable_transforms, o_off, s_off)
    if train:
        a_o = rigid(z_rotation(rng.uniform(0, 2 * np.pi)), rng.uniform(-0.005, 0.005, 3))
        a_s = rigid(z_rotation(rng.uniform(0, 2 * np.pi)), rng.uniform(-0.005, 0.005, 3))
        obj = transform_points(a_o, obj)
        sup = transform_points(a_s, sup)
        tc = a_s @ tc @ np.linalg.inv(a_o)
        clean = obj
        obj = obj + rng.normal(0, noise, obj.shape)
        sup = sup + rng.normal(0, noise, sup.shape)
    else:
        clean = obj
    return {"object": obj.astype(np.float32), "support": sup.astype(np.float32), "clean": clean, "targets": tc}


def collate_proposal(samples: list) -> dict:
    """Batch: object, support [B, 1024, 3]; clean object [B, 1024, 3]; targets [B, M, 4, 4] padded; mask [B, M]."""
    m = max(s["targets"].shape[0] for s in samples)
    b = len(samples)
    targets = np.tile(np.eye(4), (b, m, 1, 1))
    mask = np.zeros((b, m), dtype=bool)
    for i, s in enumerate(samples):
        k = s["targets"].shape[0]
        targets[i, :k], mask[i, :k] = s["targets"], True
    return {
        "object": np.stack([s["object"] for s in samples]),
        "support": np.stack([s["support"] for s in samples]),
        "clean": np.stack([s["clean"] for s in samples]).astype(np.float32),
        "targets": targets.astype(np.float32),
        "mask": mask,
    }


# ---------------------------------------------------------------------------------------------------
# Classifier samples


def classifier_candidates(items: list) -> list:
    """(record, candidate index) of every candidate the paper's filter keeps, and whose label is known."""
    return [(r, int(i)) for r in items for i in np.flatnonzero(r.keep)]


def contact_targets(xyz: np.ndarray, contacts: np.ndarray) -> dict:
    """Per point: contact label (within 1 cm of a contact point), offset to the nearest contact point,
    offset mask (within 3 cm) and the index of that contact point (-1 beyond 3 cm)."""
    n = xyz.shape[0]
    if contacts.shape[0] == 0:
        return {
            "contact_label": np.zeros(n, np.float32),
            "offset": np.zeros((n, 3), np.float32),
            "offset_mask": np.zeros(n, bool),
            "assign": np.full(n, -1, np.int64),
        }
    d2 = ((xyz[:, None, :] - contacts[None, :, :]) ** 2).sum(-1)
    nearest = np.argmin(d2, axis=1)
    dist = np.sqrt(d2[np.arange(n), nearest])
    within = dist < OFFSET_RADIUS
    return {
        "contact_label": (dist < CONTACT_RADIUS).astype(np.float32),
        "offset": (contacts[nearest] - xyz).astype(np.float32),
        "offset_mask": within,
        "assign": np.where(within, nearest, -1).astype(np.int64),
    }


def classifier_points(obj_centred: np.ndarray, sup_centred: np.ndarray, tc: np.ndarray) -> np.ndarray:
    """The classifier input [2048, 4]: the centred object moved by T_c, the centred support, the mask."""
    posed = transform_points(tc, obj_centred)
    pts = np.zeros((2048, 4), np.float64)
    pts[:1024, :3], pts[:1024, 3] = posed, 1.0
    pts[1024:, :3] = sup_centred
    return pts


def classifier_sample(
    data: TrainData, rec: ItemRecord, cand: int, rng, train: bool, noise: float = 0.003, views=None
) -> dict:
    """One candidate as the classifier sees it, with its labels. Training augmentation (paper): the whole
    scene rotated about z, shifted by +-2 cm in x / y and +-2 mm in z, Gaussian noise of 3 mm on z."""
    co, cs = pick_combos(data, rng, train, views)
    obj, o_off = data.cloud(rec.object_key, co)
    sup, s_off = data.cloud(rec.support_key, cs)
    tc = centred_transform(rec.candidate_transforms[cand], o_off, s_off)
    pts = classifier_points(obj, sup, tc)
    contacts = rec.contacts_world[cand] - s_off
    has_contacts = bool(rec.contact[cand] == 1 and contacts.shape[0] > 0)
    if contacts.shape[0] > MAX_CONTACTS:
        pick = rng.choice(contacts.shape[0], MAX_CONTACTS, replace=False) if train else np.arange(MAX_CONTACTS)
        contacts = contacts[np.sort(pick)]
    if train:
        a = rigid(z_rotation(rng.uniform(0, 2 * np.pi)), rng.uniform([-0.02, -0.02, -0.002], [0.02, 0.02, 0.002]))
        pts[:, :3] = transform_points(a, pts[:, :3])
        contacts = transform_points(a, contacts) if contacts.shape[0] else contacts
        pts[:, 2] += rng.normal(0, noise, pts.shape[0])
    targets = contact_targets(pts[:, :3], contacts if has_contacts else np.zeros((0, 3)))
    return {
        "points": pts.astype(np.float32),
        "contacts": contacts,
        "stable": np.float32(rec.stable[cand] == 1),
        "has_contacts": has_contacts,
        **targets,
    }


def collate_classifier(samples: list) -> dict:
    keys = ["points", "stable", "has_contacts", "contact_label", "offset", "offset_mask", "assign"]
    return {k: np.stack([np.asarray(s[k]) for s in samples]) for k in keys}


def epoch_order(n: int, rng: np.random.Generator) -> np.ndarray:
    return rng.permutation(n)
