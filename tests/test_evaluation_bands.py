"""The family's accuracy tables: by mount-height band, by object size, the paper's slice."""

from __future__ import annotations

from ers.learn.evaluation import (
    MOUNT_BANDS,
    OBJECT_BANDS,
    SceneScore,
    band_of,
    markdown_table,
    summarise,
)


def _score(are: float, base_z: float, radius: float, paper: bool) -> SceneScore:
    return SceneScore(
        obstacles=3,
        are=are,
        p_cells=10,
        type2=0,
        type3=1 if paper else 0,
        pose_ok=True,
        regret=0.0,
        base_z=base_z,
        target_radius=radius,
        target_height=0.12,
        paper=paper,
    )


def test_bands_hold_the_family_values_once_each() -> None:
    assert band_of(-0.35, MOUNT_BANDS) == "-0.40 to -0.25"
    assert band_of(-0.25, MOUNT_BANDS) == "-0.40 to -0.25"  # bands are (lo, hi]
    assert band_of(-0.20, MOUNT_BANDS) == "-0.25 to -0.10"
    assert band_of(0.0, MOUNT_BANDS) == band_of(-0.05, MOUNT_BANDS) == "-0.10 to +0.05"
    assert band_of(0.10, MOUNT_BANDS) == "+0.05 to +0.20"
    assert band_of(0.5, MOUNT_BANDS) == "other"
    assert [band_of(r, OBJECT_BANDS) for r in (0.025, 0.04, 0.06)] == [
        b[0] for b in OBJECT_BANDS
    ]


def test_summary_tables_by_band_and_the_paper_slice() -> None:
    scores = [
        _score(0.02, 0.0, 0.04, True),
        _score(0.04, -0.35, 0.025, False),
        _score(0.06, -0.35, 0.06, False),
    ]
    m = summarise(scores)
    assert m["are_by_mount_band"] == {"-0.40 to -0.25": 0.05, "-0.10 to +0.05": 0.02}
    assert m["scenes_by_object_band"] == {b[0]: 1 for b in OBJECT_BANDS}
    assert m["paper_slice_scenes"] == 1
    m["paper_slice"] = summarise(scores[:1])
    text = markdown_table(m)
    assert "| -0.40 to -0.25 | 2 | 0.0500 |" in text
    assert "The paper's fixed setting (1 scenes): ARE 0.0200" in text
