"""`tdatrack data crop` on fixture datasets laid out as the real ones (ImageNet VID, GOT-10k, LaSOT,
the mined NAT2021-train output): crop511 + train.json, read back by the training sampler."""

from __future__ import annotations

import json
import math
import os

import cv2
import numpy as np
import pytest

from tdatrack.cli import main
from tdatrack.config import ModelConfig
from tdatrack.data import train_sets
from tdatrack.data.sampler import AugmentConfig, TrackingSamples
from tdatrack.data.train_sets import crop_sources, open_train_set
from tdatrack.data.vid import parse_vid_xml
from tdatrack.errors import TdaError
from tdatrack.geometry import Geometry

W, H = 160, 120
COLORS = [(0, 0, 255), (0, 255, 0), (255, 0, 0), (0, 255, 255), (255, 0, 255)]  # BGR, one per track


def _frame(boxes_colors, seed=0):
    """A dim textured frame with solid colored targets (x1, y1, x2, y2) painted on it."""
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.integers(40, 110, (H, W, 3)).astype(np.uint8), (0, 0), 1.5)
    for (x1, y1, x2, y2), color in boxes_colors:
        img[int(y1):int(y2), int(x1):int(x2)] = color
    return img


def _write_jpg(path, img):
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), img, [cv2.IMWRITE_JPEG_QUALITY, 98,  # no chroma subsampling: sharp color edges
                                        cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444])


# ----------------------------------------------------------------------------- ImageNet VID

_VID_OBJECT = """\t<object>
\t\t<trackid>{tid}</trackid>
\t\t<name>n02958343</name>
\t\t<bndbox>
\t\t\t<xmax>{x2}</xmax>
\t\t\t<xmin>{x1}</xmin>
\t\t\t<ymax>{y2}</ymax>
\t\t\t<ymin>{y1}</ymin>
\t\t</bndbox>
\t\t<occluded>{occ}</occluded>
\t\t<generated>0</generated>
\t</object>
"""


def _vid_xml(folder, frame, objects):
    body = "".join(_VID_OBJECT.format(tid=t, x1=b[0], y1=b[1], x2=b[2], y2=b[3], occ=o) for t, b, o in objects)
    return (f"<annotation>\n\t<folder>{folder}</folder>\n\t<filename>{frame:06d}</filename>\n"
            f"\t<source>\n\t\t<database>ILSVRC_2015</database>\n\t</source>\n"
            f"\t<size>\n\t\t<width>{W}</width>\n\t\t<height>{H}</height>\n\t</size>\n{body}</annotation>\n")


def _vid_box(tid, f):
    x1 = 10 + 6 * f + 45 * (tid % 3)
    y1 = 12 + 3 * f + 30 * (tid % 2)
    return [x1, y1, x1 + 26 + 2 * tid, y1 + 18 + tid]


# snippet → {frame: [(trackid, occluded)]}: track 0 everywhere (occluded in frame 3), track 1 with a
# gap (frames 0-2 and 5-7: two runs), track 2 in frame 4 only (isolated: dropped); a second snippet
# with a frame without objects; a val snippet (subset e)
VID_LAYOUT = {
    ("train", "ILSVRC2015_VID_train_0000", "ILSVRC2015_train_00000000"):
        {f: [(0, int(f == 3))] + ([(1, 0)] if f not in (3, 4) else []) + ([(2, 0)] if f == 4 else [])
         for f in range(8)},
    ("train", "ILSVRC2015_VID_train_0001", "ILSVRC2015_train_00010000"):
        {f: ([(3, 0)] if f < 4 else []) for f in range(5)},
    ("val", None, "ILSVRC2015_val_00000000"): {f: [(4, 0)] for f in range(3)},
}


def make_vid(root):
    """``root/ILSVRC2015/{Annotations,Data}/VID/{train/ILSVRC2015_VID_train_000K,val}/<snippet>/``."""
    base = root / "ILSVRC2015"
    for (split, part, snippet), frames in VID_LAYOUT.items():
        rel = [split] + ([part] if part else []) + [snippet]
        ann = base.joinpath("Annotations", "VID", *rel)
        data = base.joinpath("Data", "VID", *rel)
        ann.mkdir(parents=True, exist_ok=True)
        for f, objs in frames.items():
            boxes = [(t, _vid_box(t, f), o) for t, o in objs]
            (ann / f"{f:06d}.xml").write_text(_vid_xml("/".join(rel[1:]), f, boxes))
            _write_jpg(data / f"{f:06d}.JPEG", _frame([(b, COLORS[t]) for t, b, _ in boxes], seed=f))
    return base


# ----------------------------------------------------------------------------- GOT-10k and LaSOT


def _gt_box(seq, f):
    return (8.25 + 7 * f + 11 * seq, 15.5 + 4 * f, 30.6 + seq, 21.4 + 2 * seq)  # x, y, w, h (floats)


def make_got10k(root, n_seq=2, n_frames=6, absent=(3,)):
    """``root/GOT-10k/train/GOT-10k_Train_00000K/{00000001.jpg, groundtruth.txt, absence.label,
    cover.label, meta_info.ini}`` + ``train/list.txt``; frames in ``absent`` have cover 0."""
    train = root / "GOT-10k" / "train"
    names = []
    for s in range(n_seq):
        name = f"GOT-10k_Train_{s + 1:06d}"
        names.append(name)
        d = train / name
        gts = [_gt_box(s, f) for f in range(n_frames)]
        for f, (x, y, w, h) in enumerate(gts):
            boxes = [] if f in absent else [((x, y, x + w, y + h), COLORS[s % len(COLORS)])]
            _write_jpg(d / f"{f + 1:08d}.jpg", _frame(boxes, seed=10 * s + f))
        (d / "groundtruth.txt").write_text("".join(f"{x:.4f},{y:.4f},{w:.4f},{h:.4f}\n" for x, y, w, h in gts))
        (d / "absence.label").write_text("".join(f"{int(f in absent)}\n" for f in range(n_frames)))
        (d / "cover.label").write_text("".join(f"{0 if f in absent else 8}\n" for f in range(n_frames)))
        (d / "meta_info.ini").write_text("[METAINFO]\nobject_class: car\nmotion_class: running\n")
    (train / "list.txt").write_text("\n".join(names) + "\n")
    return root / "GOT-10k"


def make_lasot(root, n_frames=5):
    """``root/LaSOT/<class>/<class>-N/{img/00000001.jpg, groundtruth.txt, full_occlusion.txt,
    out_of_view.txt, nlp.txt}``; airplane-1 has frame 2 occluded and frame 4 out of view;
    ``testing_set.txt`` names bird-1, which is left out."""
    base = root / "LaSOT"
    for s, (cls, seq) in enumerate((("airplane", "airplane-1"), ("airplane", "airplane-2"), ("bird", "bird-1"))):
        d = base / cls / seq
        gts = [tuple(round(v) for v in _gt_box(s, f)) for f in range(n_frames)]
        occ = [int(s == 0 and f == 2) for f in range(n_frames)]
        oov = [int(s == 0 and f == 4) for f in range(n_frames)]
        for f, (x, y, w, h) in enumerate(gts):
            boxes = [] if occ[f] or oov[f] else [((x, y, x + w, y + h), COLORS[s])]
            _write_jpg(d / "img" / f"{f + 1:08d}.jpg", _frame(boxes, seed=20 + 10 * s + f))
        (d / "groundtruth.txt").write_text("".join(f"{x},{y},{w},{h}\n" for x, y, w, h in gts))
        (d / "full_occlusion.txt").write_text(",".join(map(str, occ)) + "\n")
        (d / "out_of_view.txt").write_text(",".join(map(str, oov)) + "\n")
        (d / "nlp.txt").write_text(f"the {cls}\n")
    (base / "testing_set.txt").write_text("bird-1\n")
    return base


# ----------------------------------------------------------------------------- checks


def s_z(w, h, context=0.5):
    """The SiamFC context square, computed here independently of the package."""
    p = context * (w + h)
    return math.sqrt((w + p) * (h + p))


def _geo():
    return Geometry.from_config(ModelConfig())


def vid_color(name, tid):
    return COLORS[int(tid) % len(COLORS)]


def seq_color(name, tid):
    if name.startswith("GOT-10k_Train_"):
        return COLORS[(int(name[-6:]) - 1) % len(COLORS)]
    return COLORS[{"airplane/airplane-1": 0, "airplane/airplane-2": 1, "bird/bird-1": 2}[name]]


def check_readable(out, color_of=None):
    """Every crop of OUT is where the sampler reads it, with the target at the center (255, 255) at
    size (w, h)·127/s_z; a color-painted target is found there in the pixels too; the sampler
    draws a full sample."""
    index = json.loads((out / "train.json").read_text())
    cache = open_train_set("crop_cache", str(out / "crop511"))  # what paper.yaml's kind/root reads
    assert sorted(v.name for v in cache.videos) == sorted(index)
    n = 0
    for video in cache.videos:
        for tid, track in video.tracks.items():
            for i, key in enumerate(track.frames):
                x1, y1, x2, y2 = index[video.name][tid][key]
                assert (out / "crop511" / video.name / f"{key}.{int(tid):02d}.x.jpg").is_file()
                img, box = cache.crop(video, tid, i)
                assert img.shape == (511, 511, 3)
                w, h = x2 - x1, y2 - y1
                k = 127 / s_z(w, h)
                assert np.allclose([(box[0] + box[2]) / 2, (box[1] + box[3]) / 2], [255, 255])
                assert np.allclose([box[2] - box[0], box[3] - box[1]], [w * k, h * k])
                if color_of is not None:
                    color = np.array(color_of(video.name, tid))
                    mask = np.abs(img.astype(int) - color).sum(-1) < 90
                    ys, xs = np.nonzero(mask)
                    assert len(xs), f"{video.name} {tid} {key}: target color not in the crop"
                    found = [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]
                    # painted pixels int(x1) .. int(x2) - 1 end up to one source pixel inside the box,
                    # and the official warp puts pixel centers half a source pixel left and up:
                    # 1.5 source pixels, plus a crop pixel for the JPEG edge
                    assert np.allclose(found, box, atol=max(3.0, 1.5 * k + 1.0)), (video.name, tid, key, found, box)
                n += 1
    assert n == sum(len(f) for v in index.values() for f in v.values())
    geo = _geo()
    still = AugmentConfig(shift=0, scale=0, blur=0, color=0)
    samples = TrackingSamples([cache], geo, length=4, frame_range=5, template_aug=still, search_aug=still)
    s = samples[0]
    assert s["template"].shape == (3, geo.exemplar_size, geo.exemplar_size)
    assert s["search"].shape == (4, 3, geo.instance_size, geo.instance_size)
    bx = s["bbox"].numpy()
    c = (geo.instance_size - 1) / 2
    assert np.allclose([(bx[0] + bx[2]) / 2, (bx[1] + bx[3]) / 2], [c, c], atol=1e-3)
    return index


def _mtimes(out):
    return {p: p.stat().st_mtime_ns for p in sorted(out.rglob("*")) if p.is_file()}


def _cli(capsys, *args):
    capsys.readouterr()
    code = main(["data", "crop", "--quiet", *map(str, args)])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


# ----------------------------------------------------------------------------- VID


def test_vid_xml_parse(tmp_path):
    base = make_vid(tmp_path)
    snip = base / "Annotations/VID/train/ILSVRC2015_VID_train_0000/ILSVRC2015_train_00000000"
    fr = parse_vid_xml(snip / "000003.xml")
    assert fr.key == "000003" and fr.size == (W, H)
    assert [(o.trackid, o.occluded, o.box) for o in fr.objects] == [(0, 1, tuple(_vid_box(0, 3)))]
    assert fr.image == base / "Data/VID/train/ILSVRC2015_VID_train_0000/ILSVRC2015_train_00000000/000003.JPEG"
    assert fr.objects[0].name == "n02958343"


def test_vid_crop_layout_and_sampler(tmp_path, capsys):
    make_vid(tmp_path)
    out = tmp_path / "vid"
    code, stdout, err = _cli(capsys, "--root", tmp_path / "ILSVRC2015", "--out", out)
    assert code == 0, err
    index = check_readable(out, vid_color)
    a = "a/ILSVRC2015_train_00000000"
    assert sorted(index) == [a, "b/ILSVRC2015_train_00010000", "e/ILSVRC2015_val_00000000"]
    assert sorted(index[a]) == ["00", "01"]  # track 2 (one isolated frame) dropped
    assert sorted(index[a]["00"]) == [f"{f:06d}" for f in range(8)]  # the occluded frame kept
    # both runs of the track with a gap (the official gen_json keeps only the last)
    assert sorted(index[a]["01"]) == [f"{f:06d}" for f in (0, 1, 2, 5, 6, 7)]
    assert index[a]["01"]["000005"] == _vid_box(1, 5)  # integer x1, y1, x2, y2 as in the XML
    assert sorted(index["b/ILSVRC2015_train_00010000"]["03"]) == [f"{f:06d}" for f in range(4)]
    assert f"{sum(len(t) for v in index.values() for t in v.values())} crops" in stdout
    # resume: nothing written, train.json untouched
    before = _mtimes(out)
    code, stdout, _ = _cli(capsys, "--root", tmp_path / "ILSVRC2015", "--out", out)
    assert code == 0 and "up to date" in stdout and " 0 cut" in stdout
    assert _mtimes(out) == before
    # the official behaviour, and the options
    legacy = crop_sources(tmp_path / "ILSVRC2015", tmp_path / "legacy", legacy_vid_runs=True, vid_val=False,
                          drop_occluded=True, progress=False)
    lindex = json.loads(legacy.path.read_text())
    assert sorted(lindex) == [a, "b/ILSVRC2015_train_00010000"]  # no val (subset e)
    assert sorted(lindex[a]["01"]) == ["000005", "000006", "000007"]
    assert sorted(lindex[a]["00"]) == ["000004", "000005", "000006", "000007"]  # frame 3 dropped: 2 runs, last kept


def test_vid_linked_subsets_not_read_twice(tmp_path):
    """The pysot readme links ILSVRC2015_VID_train_0000 as a/, ... and val as e/."""
    base = make_vid(tmp_path)
    for kind in ("Annotations", "Data"):
        train = base / kind / "VID" / "train"
        os.symlink(train / "ILSVRC2015_VID_train_0000", train / "a")
        os.symlink(base / kind / "VID" / "val", train / "e")
    res = crop_sources(base, tmp_path / "out", progress=False)
    assert res.videos == 3 and min(json.loads(res.path.read_text())) == "a/ILSVRC2015_train_00000000"


def test_vid_malformed_xml_names_file_and_line(tmp_path, capsys):
    base = make_vid(tmp_path)
    bad = base / "Annotations/VID/train/ILSVRC2015_VID_train_0001/ILSVRC2015_train_00010000/000002.xml"
    text = bad.read_text().splitlines()
    line = next(i for i, t in enumerate(text) if "</bndbox>" in t)
    text[line] = "\t\t</bndbx>"
    bad.write_text("\n".join(text) + "\n")
    for workers in ("1", "2"):
        code, _, err = _cli(capsys, "--root", base, "--out", tmp_path / "out", "--workers", workers)
        assert code == 2
        assert err.count("\n") == 1 and "Traceback" not in err
        assert f"{bad}:{line + 1}:" in err and "malformed XML" in err
    # a well-formed XML with a field that is not a number: the file and the object's line
    text[line] = "\t\t</bndbox>"
    text[next(i for i, t in enumerate(text) if "<xmin>" in t)] = "\t\t\t<xmin>left</xmin>"
    bad.write_text("\n".join(text) + "\n")
    code, _, err = _cli(capsys, "--root", base, "--out", tmp_path / "out")
    obj_line = next(i for i, t in enumerate(text) if "<bndbox>" in t) + 1
    assert code == 2 and err.count("\n") == 1 and f"{bad}:{obj_line}:" in err and "xmin" in err


def test_vid_missing_frame_named(tmp_path, capsys):
    base = make_vid(tmp_path)
    rel = "VID/train/ILSVRC2015_VID_train_0000/ILSVRC2015_train_00000000/000004"
    (base / "Data" / f"{rel}.JPEG").unlink()
    code, _, err = _cli(capsys, "--root", base, "--out", tmp_path / "out")
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert str(base / "Annotations" / f"{rel}.xml") in err and str(base / "Data" / f"{rel}.JPEG") in err
    assert "not on disk" in err


# ----------------------------------------------------------------------------- GOT-10k


def test_got10k_crop_layout_sampler_and_resume(tmp_path, capsys):
    make_got10k(tmp_path, n_seq=3)
    out = tmp_path / "got"
    code, stdout, err = _cli(capsys, "--root", tmp_path / "GOT-10k", "--out", out)  # the folder holding train/
    assert code == 0, err
    index = check_readable(out, seq_color)
    assert sorted(index) == [f"GOT-10k_Train_{s:06d}" for s in (1, 2, 3)]
    frames = index["GOT-10k_Train_000002"]["00"]
    assert sorted(frames) == ["000000", "000001", "000002", "000004", "000005"]  # frame 3 absent
    x, y, w, h = _gt_box(1, 5)
    assert frames["000005"] == [int(x), int(y), int(x) + int(w), int(y) + int(h)]  # the official int() box
    before = _mtimes(out)
    code, stdout, _ = _cli(capsys, "--root", tmp_path / "GOT-10k" / "train", "--out", out, "--dataset", "GOT-10k")
    assert code == 0 and "up to date" in stdout and "0 cut" in stdout and "15 already there" in stdout
    assert _mtimes(out) == before
    # an interrupted run: a lost crop is cut again, the others kept
    lost = out / "crop511" / "GOT-10k_Train_000001" / "000002.00.x.jpg"
    lost.unlink()
    res = crop_sources(tmp_path / "GOT-10k", out, workers=2, progress=False)
    assert (res.written, res.kept, res.index_written) == (1, 14, False) and lost.is_file()


def test_got10k_each_annotation_read_once(tmp_path, monkeypatch):
    make_got10k(tmp_path, n_seq=4, n_frames=2, absent=())
    reads = []
    real = train_sets.read_gt
    monkeypatch.setattr(train_sets, "read_gt", lambda p: (reads.append(str(p)), real(p))[1])
    crop_sources(tmp_path / "GOT-10k", tmp_path / "out", progress=False)
    assert sorted(reads) == sorted(set(reads)) and len(reads) == 4


def test_got10k_missing_frame_and_bad_line(tmp_path, capsys):
    root = make_got10k(tmp_path)
    seq = root / "train" / "GOT-10k_Train_000002"
    (seq / "00000003.jpg").unlink()
    code, _, err = _cli(capsys, "--root", root, "--out", tmp_path / "out")
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert f"{seq / 'groundtruth.txt'}: line 3" in err and str(seq / "00000003.jpg") in err
    _write_jpg(seq / "00000003.jpg", _frame([]))
    lines = (seq / "groundtruth.txt").read_text().splitlines()
    lines[4] = "12.0,abc,3,4"
    (seq / "groundtruth.txt").write_text("\n".join(lines) + "\n")
    code, _, err = _cli(capsys, "--root", root, "--out", tmp_path / "out")
    assert code == 2 and err.count("\n") == 1 and f"{seq / 'groundtruth.txt'}:5:" in err
    lines[4] = "12.0,13.0,3,4"
    (seq / "groundtruth.txt").write_text("\n".join(lines) + "\n")
    (seq / "absence.label").write_text("0\n0\n")
    code, _, err = _cli(capsys, "--root", root, "--out", tmp_path / "out")
    assert code == 2 and err.count("\n") == 1 and str(seq / "absence.label") in err


# ----------------------------------------------------------------------------- LaSOT


def test_lasot_crop_layout_and_sampler(tmp_path, capsys):
    make_lasot(tmp_path)
    out = tmp_path / "lasot"
    code, _, err = _cli(capsys, "--root", tmp_path / "LaSOT", "--out", out, "--workers", "2")
    assert code == 0, err
    index = check_readable(out, seq_color)
    assert sorted(index) == ["airplane/airplane-1", "airplane/airplane-2"]  # bird-1 is a test video
    assert sorted(index["airplane/airplane-1"]["00"]) == ["000000", "000001", "000003"]  # occluded, out of view
    assert len(index["airplane/airplane-2"]["00"]) == 5


def test_any_benchmark_layout_keeps_float_boxes(tmp_path, capsys):
    """``data_seq/<seq>/*.jpg`` + ``anno/<seq>.txt`` (the ``tdatrack synth`` layout): opened once,
    boxes kept to 0.01 px (small synthetic targets would move a pixel under int())."""
    root = tmp_path / "bench"
    for s in range(2):
        gts = [_gt_box(s, f) for f in range(4)]
        for f, (x, y, w, h) in enumerate(gts):
            _write_jpg(root / "data_seq" / f"seq{s}" / f"{f + 1:06d}.jpg",
                       _frame([((x, y, x + w, y + h), COLORS[s])], seed=f))
        (root / "anno").mkdir(parents=True, exist_ok=True)
        (root / "anno" / f"seq{s}.txt").write_text("".join(f"{x},{y},{w},{h}\n" for x, y, w, h in gts))
    code, _, err = _cli(capsys, "--root", root, "--out", tmp_path / "out")
    assert code == 0, err
    index = check_readable(tmp_path / "out", lambda name, tid: COLORS[int(name[-1])])
    x, y, w, h = _gt_box(1, 2)
    assert index["seq1"]["00"]["000002"] == [round(x, 2), round(y, 2), round(x + w, 2), round(y + h, 2)]


def test_sources_merge_and_collide(tmp_path):
    make_lasot(tmp_path)
    make_got10k(tmp_path, n_seq=1)
    res = crop_sources([tmp_path / "LaSOT", tmp_path / "GOT-10k"], tmp_path / "out", progress=False)
    assert res.videos == 3
    with pytest.raises(TdaError, match="in more than one"):
        crop_sources([tmp_path / "LaSOT", tmp_path / "LaSOT"], tmp_path / "out2", progress=False)
    with pytest.raises(TdaError, match="unknown dataset 'imagenet21k'.*vid, got10k, lasot, nat"):
        crop_sources(tmp_path / "LaSOT", tmp_path / "out3", dataset="imagenet21k", progress=False)


# ----------------------------------------------------------------------------- mined NAT2021-train


def _mine(tmp_path, out, crops=True):
    from mining_helpers import make_video, write_detections

    from tdatrack.mining.mine import MineOptions, discover_videos, mine

    for i, name in enumerate(("0001", "0002")):
        gt = make_video(tmp_path / "train_clip" / name, n_frames=14, objects=2 if i == 0 else 1, seed=i)
        write_detections(tmp_path / "dets", name, gt)
    mine(discover_videos([tmp_path / "train_clip"]), out,
         # the online association: these tests are about the output's layout, not the association
         MineOptions(prompt="car", detector="precomputed", detections=str(tmp_path / "dets"), crops=crops,
                     association="tdatrack"),
         progress=False, log=lambda *_: None)
    return json.loads((out / "train.json").read_text())


def test_mined_nat_output(tmp_path, capsys):
    mined = _mine(tmp_path, tmp_path / "mined")
    out = tmp_path / "nat"
    code, stdout, err = _cli(capsys, "--root", tmp_path / "mined", "--out", out, "--dataset", "nat")
    assert code == 0, err
    index = check_readable(out)
    assert index == mined  # the mined boxes as they are, every track (ids as tdatrack mine numbers them)
    n = sum(len(f) for v in index.values() for f in v.values())
    assert f"0 cut, {n} linked" in stdout
    src = tmp_path / "mined" / "crop511" / "0001" / "01" / "000003.00.x.jpg"
    dst = out / "crop511" / "0001" / "000003.01.x.jpg"
    assert dst.read_bytes() == src.read_bytes()
    # mined without crops: they are cut from the frames the part file names, as mine would cut them
    _mine(tmp_path, tmp_path / "bare", crops=False)
    assert not (tmp_path / "bare" / "crop511").exists()
    res = crop_sources(tmp_path / "bare", tmp_path / "nat2", progress=False)
    assert res.written == n and json.loads(res.path.read_text()) == mined
    check_readable(tmp_path / "nat2")
    again = cv2.imread(str(tmp_path / "nat2" / "crop511" / "0001" / "000003.01.x.jpg")).astype(float)
    assert np.abs(again - cv2.imread(str(src)).astype(float)).mean() < 3
    with pytest.raises(TdaError, match="already a crop cache"):
        crop_sources(tmp_path / "mined", tmp_path / "mined", progress=False)
    # a crop gone from a mine output that cannot be cut again: named
    (tmp_path / "bare" / "parts" / "0002.json").unlink()
    code, _, err = _cli(capsys, "--root", tmp_path / "bare", "--out", tmp_path / "nat3")
    assert code == 2 and err.count("\n") == 1 and "0002" in err and "not on disk" in err


# ----------------------------------------------------------------------------- NAT2021 train_clip


def make_nat_raw(tmp):
    """NAT2021/train_clip/<video>/00000001.jpg ... and one x,y,w,h pseudo-label file per video."""
    boxes = {"0001car1": [(10.7, 20.2, 35.6, 25.9), (12.0, 21.0, 35.0, 26.0), (float("nan"),) * 4,
                          (14.5, 22.5, 36.5, 26.5)],
             "0002person3": [(60.0, 40.0, 12.3, 30.8), (61.0, 41.0, 12.0, 30.0)]}
    for v, rows in boxes.items():
        for f, (x, y, w, h) in enumerate(rows):
            paint = [] if math.isnan(x) else [((x, y, x + w, y + h), COLORS[len(v) % 5])]
            _write_jpg(tmp / "NAT2021" / "train_clip" / v / f"{f + 1:08d}.jpg", _frame(paint, seed=f))
        (tmp / "labels").mkdir(exist_ok=True)
        (tmp / "labels" / f"{v}.txt").write_text("".join(f"{x},{y},{w},{h}\n" for x, y, w, h in rows))
    return boxes


def test_nat_raw_train_clip_with_pseudo_labels(tmp_path, capsys):
    boxes = make_nat_raw(tmp_path)
    out = tmp_path / "out"
    code, stdout, err = _cli(capsys, "--root", tmp_path / "NAT2021", "--labels", tmp_path / "labels", "--out", out)
    assert code == 0, err
    index = check_readable(out, lambda name, tid: COLORS[len(name) % 5])
    assert sorted(index) == ["0001car1", "0002person3"]
    car = index["0001car1"]["00"]
    assert sorted(car) == ["000000", "000001", "000003"]  # the NaN line (frame 3) is left out
    # the official gen_json box: int of each value (10 + 35, not int(10.7 + 35.6) = 46)
    assert car["000000"] == [10, 20, 45, 45]
    # the crop is the official one of the frame, 0-based key -> 1-based 8-digit file
    frame = cv2.imread(str(tmp_path / "NAT2021" / "train_clip" / "0001car1" / "00000004.jpg"))
    crop = cv2.imread(str(out / "crop511" / "0001car1" / "000003.00.x.jpg"))
    want = cv2.imdecode(cv2.imencode(".jpg", train_sets.cache_crop(frame, car["000003"]))[1], cv2.IMREAD_COLOR)
    np.testing.assert_array_equal(crop, want)
    assert len(boxes["0002person3"]) == len(index["0002person3"]["00"])


def test_nat_raw_bad_input(tmp_path, capsys):
    make_nat_raw(tmp_path)
    code, _, err = _cli(capsys, "--root", tmp_path / "NAT2021" / "train_clip", "--out", tmp_path / "o")
    assert code != 0 and "need --labels" in err and "Traceback" not in err
    (tmp_path / "labels" / "0002person3.txt").unlink()
    code, _, err = _cli(capsys, "--root", tmp_path / "NAT2021", "--labels", tmp_path / "labels", "--out", tmp_path / "o")
    assert code != 0 and "0002person3.txt" in err
    (tmp_path / "labels" / "0002person3.txt").write_text("1,2,3,4\n1,2,x,4\n")
    code, _, err = _cli(capsys, "--root", tmp_path / "NAT2021", "--labels", tmp_path / "labels", "--out", tmp_path / "o")
    assert code != 0 and "0002person3.txt:2:" in err
    (tmp_path / "labels" / "0002person3.txt").write_text("1,2,3,4\n1,2,3,4\n1,2,3,4\n")
    code, _, err = _cli(capsys, "--root", tmp_path / "NAT2021", "--labels", tmp_path / "labels", "--out", tmp_path / "o")
    assert code != 0 and "line 3" in err and "00000003.jpg" in err  # a label line with no frame
    code, _, err = _cli(capsys, "--root", tmp_path / "NAT2021", "--labels", tmp_path / "labels", "--out",
                        tmp_path / "o", "--dataset", "got10k")
    assert code != 0 and "--labels" in err
