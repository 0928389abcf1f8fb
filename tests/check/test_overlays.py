"""Pixel values of the checker's pictures, against hand-made inputs."""

import numpy as np

from trumans_vision.check import overlays as O


def test_segmentation_boundaries_use_the_instance_colour():
    img = np.full((20, 20, 3), 100, np.uint8)
    seg = np.zeros((20, 20), np.int32)
    seg[5:15, 5:15] = 3
    out = O.segmentation_overlay(img, seg)
    assert tuple(out[5, 5]) == O.instance_colour(3)  # the square's corner is on its boundary
    assert tuple(out[0, 0]) == (75, 75, 75)  # background only dimmed
    inside = out[10, 10].astype(int)
    expect = (0.75 * 75 + 0.25 * np.array(O.instance_colour(3))).astype(int)
    assert np.abs(inside - expect).max() <= 1
    assert O.instance_colour(3) != O.instance_colour(4)


def test_depth_residual_signs_and_missing_depth():
    body = np.zeros((4, 4), np.float32)
    body[1:3, 1:3] = 2.0
    obs = np.full((4, 4), 3.0, np.float32)
    obs[1, 1] = 1.9  # observed nearer than the body: red
    obs[1, 2] = 2.1  # farther: blue
    obs[2, 1] = 2.0  # agrees: white
    obs[2, 2] = 0.0  # no observed depth: grey
    dmap, rmap = O.depth_panels(obs, body)
    r, b = rmap[1, 1].astype(int), rmap[1, 2].astype(int)  # +-10 cm: the ends of RdBu (dark red / blue)
    assert r[0] > r[2] + 50 and r[0] > r[1] + 50
    assert b[2] > b[0] + 50
    assert rmap[2, 1].min() > 230
    assert tuple(rmap[2, 2]) == (128, 128, 128)
    assert tuple(rmap[0, 0]) == (0, 0, 0)  # not on the body
    assert tuple(dmap[2, 2]) == (0, 0, 0)  # no depth: black in the depth map


def test_body_overlay_outline_and_joints():
    img = np.zeros((30, 30, 3), np.uint8)
    mask = np.zeros((30, 30), bool)
    mask[10:20, 10:20] = True
    uv = np.array([[15.5, 15.5], [15.5, 25.5]])
    out = O.body_overlay(img, mask, uv, np.array([-1, 0]))
    assert out[10, 15, 1] > 200 and out[10, 15, 0] < 100  # green outline on the mask's top edge
    assert out[15, 15, 0] > 200  # red joint dot at pixel (15, 15)
    assert out[20, 15, 0] > 200 and out[20, 15, 1] > 150  # yellow bone between the two joints


def test_hstack_and_thumbnail_sizes():
    a = np.zeros((10, 20, 3), np.uint8)
    b = np.zeros((20, 20, 3), np.uint8)
    assert O.hstack([a, b], height=10, gap=4).shape == (10, 20 + 4 + 10, 3)
    assert O.thumbnail(np.zeros((100, 200, 3), np.uint8), 50).shape == (25, 50, 3)
