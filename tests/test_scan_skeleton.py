"""The skeleton choice (game_engine | mixamo) reaches the fit, the pipeline and the commands."""

import pytest

from scapekit.errors import BadInputError
from scapekit.fit.solver import POSE_BONES, pose_bones
from scapekit.pipeline import SKELETONS, Pipeline


@pytest.mark.parametrize("skeleton", SKELETONS)
def test_every_skeleton_has_the_fits_pose_bones(template, skeleton):
    names = template.skeleton(skeleton).bone_names
    pairs = pose_bones(names)
    assert [canonical for _, canonical in pairs] == list(POSE_BONES)  # all of them, in order
    assert all(bone in names for bone, _ in pairs) and len({b for b, _ in pairs}) == len(pairs)
    if skeleton == "mixamo":  # exactly as Mixamo writes them
        assert dict((c, b) for b, c in pairs)["upperarm_l"] == "mixamorig:LeftArm"


def test_pipeline_refuses_an_unknown_skeleton(tmp_path):
    with pytest.raises(BadInputError, match="skeleton"):
        Pipeline(tmp_path / "scan.ply", skeleton="unreal")


@pytest.mark.parametrize("command", ["rig", "reshape", "stimuli"])
def test_scan_commands_take_the_loader_and_skeleton_options(command):
    from scapekit.cli import build_parser

    args = build_parser().parse_args([command, "s.glb", "-o", "out", "--skeleton", "mixamo",
                                      "--height", "172", "--keep-support"])
    assert (args.skeleton, args.height_cm, args.keep_support) == ("mixamo", 172.0, True)


def test_fit_and_demo_take_the_skeleton():
    from scapekit.cli import build_parser

    parser = build_parser()
    assert parser.parse_args(["fit", "s.ply", "-o", "f.glb", "--skeleton", "mixamo"]).skeleton == "mixamo"
    assert parser.parse_args(["demo", "--skeleton", "mixamo"]).skeleton == "mixamo"
    with pytest.raises(SystemExit):
        parser.parse_args(["fit", "s.ply", "-o", "f.glb", "--keep-support"])  # no scan in a fit GLB
