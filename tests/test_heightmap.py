"""Height maps against hand-computed arrays and an independent per-pixel geometric reference.

Small maps: 20 x 20 pixels over the 0.5 m table, so a pixel is 0.025 m and its centres sit at odd
multiples of 0.0125 m. Object centres are placed on pixel centres and sizes chosen so that no pixel
centre lies on a footprint boundary, which keeps float32 and the float64 reference in agreement.
"""

import functools
import math

import jax
import numpy as np
import pytest

from mjx_strike.core.heightmap import (
    HEIGHTMAP_RESOLUTION,
    SHAPE_BOX,
    SHAPE_CYLINDER,
    render_heightmap,
)

RES = 20
HALF = 0.25
PIXEL = 2 * HALF / RES
SLOTS = 3  # target + 2 obstacles; every scene is padded to this so each function compiles once


def box(x, y, yaw, length, breadth, height):
    return (SHAPE_BOX, (x, y, yaw), (length, breadth, height))


def cylinder(x, y, radius, height, yaw=0.0):
    # The middle size entry is documented as unused for cylinders: make it absurd to prove it.
    return (SHAPE_CYLINDER, (x, y, yaw), (radius, 0.3, height))


def scene_arrays(objects, valid=None):
    """Pad a list of objects to SLOTS slots: (shape_kinds, poses, sizes, valid) numpy arrays."""
    kinds = np.zeros(SLOTS, np.int32)
    poses = np.zeros((SLOTS, 3), np.float32)
    sizes = np.zeros((SLOTS, 3), np.float32)
    mask = np.zeros(SLOTS, bool)
    for k, (kind, pose, size) in enumerate(objects):
        kinds[k], poses[k], sizes[k], mask[k] = kind, pose, size, True
    if valid is not None:
        mask[: len(valid)] = valid
    return kinds, poses, sizes, mask


def reference_heightmap(kinds, poses, sizes, valid, resolution=RES, half_extent=HALF):
    """Per-pixel loop in float64: boxes as convex corner polygons, cylinders as discs."""
    pixel = 2 * half_extent / resolution
    hmap = np.zeros((resolution, resolution))
    for kind, (cx, cy, yaw), (s0, s1, height), present in zip(kinds, poses, sizes, valid):
        if not present:
            continue
        if kind == SHAPE_BOX:
            c, s = math.cos(yaw), math.sin(yaw)
            local = [(s0 / 2, s1 / 2), (-s0 / 2, s1 / 2), (-s0 / 2, -s1 / 2), (s0 / 2, -s1 / 2)]
            corners = [(cx + c * a - s * b, cy + s * a + c * b) for a, b in local]  # counter-clockwise
        for row in range(resolution):
            for col in range(resolution):
                px = -half_extent + (col + 0.5) * pixel
                py = half_extent - (row + 0.5) * pixel
                if kind == SHAPE_BOX:
                    inside = all(
                        (bx - ax) * (py - ay) - (by - ay) * (px - ax) >= 0
                        for (ax, ay), (bx, by) in zip(corners, corners[1:] + corners[:1])
                    )
                else:
                    inside = math.hypot(px - cx, py - cy) <= s0
                if inside:
                    hmap[row, col] = max(hmap[row, col], height)
    return hmap.astype(np.float32)


def covered_pixels(hmap):
    return {(int(r), int(c)) for r, c in zip(*np.nonzero(np.asarray(hmap)))}


@pytest.fixture(scope="module")
def render():
    return jax.jit(functools.partial(render_heightmap, resolution=RES, half_extent=HALF))


@pytest.fixture(scope="module")
def render_batch():
    return jax.jit(jax.vmap(functools.partial(render_heightmap, resolution=RES, half_extent=HALF)))


def test_axis_aligned_box_matches_hand_computed_map(render):
    # Centre (0.0125, 0.0625) is the centre of pixel (row 7, col 10); half sizes 0.045 x 0.02
    # reach one pixel either side in x and none in y.
    arrays = scene_arrays([box(0.0125, 0.0625, 0.0, 0.09, 0.04, 0.03)])
    expected = np.zeros((RES, RES), np.float32)
    expected[7, 9:12] = 0.03
    hmap = np.asarray(render(*arrays))
    assert hmap.shape == (RES, RES) and hmap.dtype == np.float32
    np.testing.assert_array_equal(hmap, expected)
    np.testing.assert_array_equal(hmap, reference_heightmap(*arrays))


def test_box_rotated_45_degrees_covers_a_diamond(render):
    # 0.09 m square on the centre of pixel (9, 10): rotated by 45 degrees its footprint is the
    # diamond |dx| + |dy| <= 0.0636 m, i.e. |drow| + |dcol| <= 2 pixels (13 pixels); unrotated
    # it would be the 3 x 3 block |drow|, |dcol| <= 1.
    arrays = scene_arrays([box(0.0125, 0.0125, math.pi / 4, 0.09, 0.09, 0.04)])
    hmap = np.asarray(render(*arrays))
    expected = {(9 + dr, 10 + dc) for dr in range(-2, 3) for dc in range(-2, 3) if abs(dr) + abs(dc) <= 2}
    assert covered_pixels(hmap) == expected
    assert hmap[9, 12] == np.float32(0.04)  # inside the diamond, outside the unrotated box
    assert hmap[7, 10] == np.float32(0.04)  # likewise along y
    assert hmap[8, 11] == np.float32(0.04)  # inside both
    assert hmap[8, 12] == 0.0  # inside neither
    np.testing.assert_array_equal(hmap, reference_heightmap(*arrays))


def test_cylinder_covers_a_disc_whatever_its_yaw(render):
    # Centre on pixel (13, 5); radius 0.055 m = 2.2 pixels: offsets with drow^2 + dcol^2 <= 4.84.
    expected = {(13 + dr, 5 + dc) for dr in range(-2, 3) for dc in range(-2, 3) if dr * dr + dc * dc <= 4}
    for yaw in (0.0, 0.7):
        arrays = scene_arrays([cylinder(-0.1125, -0.0875, 0.055, 0.06, yaw=yaw)])
        hmap = np.asarray(render(*arrays))
        assert covered_pixels(hmap) == expected
        assert set(np.unique(hmap)) == {np.float32(0.0), np.float32(0.06)}
        np.testing.assert_array_equal(hmap, reference_heightmap(*arrays))


def test_overlapping_objects_take_the_larger_height(render):
    low_box = box(0.0125, 0.0125, 0.0, 0.09, 0.09, 0.03)  # rows 8-10, cols 9-11
    tall_cylinder = cylinder(0.0625, 0.0125, 0.03, 0.06)  # row 9 cols 11-13, rows 8 and 10 col 12
    expected = np.zeros((RES, RES), np.float32)
    expected[8:11, 9:12] = 0.03
    expected[9, 11:14] = 0.06
    expected[8, 12] = expected[10, 12] = 0.06
    for objects in ([low_box, tall_cylinder], [tall_cylinder, low_box]):
        arrays = scene_arrays(objects)
        hmap = np.asarray(render(*arrays))
        np.testing.assert_array_equal(hmap, expected)
        np.testing.assert_array_equal(hmap, reference_heightmap(*arrays))


def test_absent_objects_contribute_nothing(render):
    target = box(-0.0375, 0.0375, 0.3, 0.1, 0.08, 0.03)
    tall_obstacle = box(-0.0125, 0.0125, 0.0, 0.1, 0.1, 0.08)
    alone = np.asarray(render(*scene_arrays([target])))
    with_absent = np.asarray(render(*scene_arrays([target, tall_obstacle], valid=[True, False])))
    np.testing.assert_array_equal(with_absent, alone)
    assert alone.max() == np.float32(0.03)
    nothing = np.asarray(render(*scene_arrays([target, tall_obstacle], valid=[False, False])))
    np.testing.assert_array_equal(nothing, np.zeros((RES, RES), np.float32))


def test_object_partly_off_the_table_is_clipped_by_the_image(render):
    # Spans x in [0.1825, 0.2925]: only columns 17-19 are inside the image, on row 10.
    arrays = scene_arrays([box(0.2375, -0.0125, 0.0, 0.11, 0.04, 0.05)])
    expected = np.zeros((RES, RES), np.float32)
    expected[10, 17:20] = 0.05
    hmap = np.asarray(render(*arrays))
    np.testing.assert_array_equal(hmap, expected)
    np.testing.assert_array_equal(hmap, reference_heightmap(*arrays))


def test_orientation_far_side_on_top_rows_and_right_side_on_right_columns(render):
    far = covered_pixels(render(*scene_arrays([box(0.0, 0.15, 0.0, 0.06, 0.06, 0.03)])))
    near = covered_pixels(render(*scene_arrays([box(0.0, -0.15, 0.0, 0.06, 0.06, 0.03)])))
    right = covered_pixels(render(*scene_arrays([cylinder(0.15, 0.0, 0.03, 0.03)])))
    left = covered_pixels(render(*scene_arrays([cylinder(-0.15, 0.0, 0.03, 0.03)])))
    assert far and all(r < RES // 2 for r, _ in far)
    assert near and all(r >= RES // 2 for r, _ in near)
    assert right and all(c >= RES // 2 for _, c in right)
    assert left and all(c < RES // 2 for _, c in left)


def random_scenes(count, seed=0):
    """Rotated target boxes with a box and a cylinder obstacle, stacked along a batch axis."""
    rng = np.random.default_rng(seed)
    scenes = []
    for _ in range(count):
        objects = [
            box(*rng.uniform(-0.2, 0.2, 2), rng.uniform(-math.pi, math.pi),
                *rng.uniform(0.08, 0.12, 2), rng.uniform(0.02, 0.05)),
            box(*rng.uniform(-0.2, 0.2, 2), rng.uniform(-math.pi, math.pi),
                *rng.uniform(0.03, 0.12, 2), rng.uniform(0.02, 0.08)),
            cylinder(*rng.uniform(-0.2, 0.2, 2), rng.uniform(0.015, 0.05), rng.uniform(0.02, 0.08)),
        ]
        scenes.append(scene_arrays(objects, valid=rng.uniform(size=SLOTS) < 0.8))
    return [np.stack(field) for field in zip(*scenes)]


def test_vmap_over_a_batch_equals_single_calls(render, render_batch):
    batch = random_scenes(6)
    maps = np.asarray(render_batch(*batch))
    assert maps.shape == (6, RES, RES) and maps.dtype == np.float32
    for b in range(6):
        single = [field[b] for field in batch]
        np.testing.assert_array_equal(maps[b], np.asarray(render(*single)))
        np.testing.assert_array_equal(maps[b], reference_heightmap(*single))


def test_default_resolution_gives_a_network_ready_map():
    hmap = jax.jit(render_heightmap)(*scene_arrays([box(0.0, 0.0, 0.2, 0.1, 0.1, 0.04)]))
    assert hmap.shape == (HEIGHTMAP_RESOLUTION, HEIGHTMAP_RESOLUTION) and hmap.dtype == np.float32
    assert float(hmap.max()) == pytest.approx(0.04)
