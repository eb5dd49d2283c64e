import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco.mjx._src import collision_driver

from mjx_strike.core.shapes import ShapeKind
from mjx_strike.sim import model as model_lib
from mjx_strike.sim.mjx_backend import mjx
from mjx_strike.sim.model import ObjectParams


def params():
    return ObjectParams(
        target_size=jnp.array([0.11, 0.09, 0.035]),
        target_mass=jnp.array(0.3),
        obstacle_kind=jnp.array([ShapeKind.CYLINDER, ShapeKind.BOX]),
        obstacle_size=jnp.array([[0.04, 0.04, 0.06], [0.05, 0.03, 0.07]]),
        obstacle_mass=jnp.array([0.15, 0.08]),
        obstacle_present=jnp.array([True, True]),
        friction=jnp.array(0.8),
    )


@pytest.mark.parametrize("builder", [model_lib.full_model, model_lib.tip_model])
@pytest.mark.parametrize("with_obstacles", [False, True])
def test_models_load_in_both_engines(builder, with_obstacles):
    m = builder(with_obstacles=with_obstacles)
    mjx.put_model(m)  # refuses unsupported collision pairs
    d = mujoco.MjData(m)
    mujoco.mj_step(m, d)
    assert np.all(np.isfinite(d.qpos))


def test_the_file_loads_directly():
    m = mujoco.MjModel.from_xml_path(str(model_lib.MODEL_PATH))
    mjx.put_model(m)
    assert m.njnt == 6 + 3  # six arm hinges, three free bodies
    for name in model_lib.ARM_JOINTS:
        assert m.joint(name).type == mujoco.mjtJoint.mjJNT_HINGE


def _pair_names(m):
    mx, d = mjx.put_model(m), mjx.make_data(m)
    names = set()
    for contact in collision_driver._contact_groups(mx, d).values():
        for a, b in np.asarray(contact.geom):
            names.add(frozenset((m.geom(int(a)).name, m.geom(int(b)).name)))
    return names


def test_only_the_striking_sphere_objects_and_table_collide():
    pairs = _pair_names(model_lib.full_model(with_obstacles=False))
    assert pairs == {frozenset(("table", "target_geom")), frozenset(("tip_geom", "target_geom"))}
    pairs = _pair_names(model_lib.tip_model(with_obstacles=True))
    colliders = {"table", "tip_geom", "target_geom"} | {
        f"obstacle{i}_{s}" for i in range(2) for s in ("box", "cylinder")
    }
    assert set().union(*pairs) == colliders
    assert frozenset(("table", "tip_geom")) not in pairs
    # target-table, tip-target, and per obstacle slot 2 geoms x (table, tip, target), plus the
    # 4 geom pairs between the two slots.
    assert len(pairs) == 2 + 2 * 2 * 3 + 4


@pytest.mark.parametrize("builder", [model_lib.tip_model, model_lib.full_model])
def test_mjx_parameters_equal_a_model_compiled_with_them(builder):
    p = params()
    base = builder(with_obstacles=True)
    index = model_lib.ModelIndex.of(base)
    mx = mjx.put_model(base)
    applied = jax.jit(
        lambda p: model_lib.apply_params_mjx(mx, index, p, model_lib.nominal_cylinder_meshes(mx, index))
    )(p)
    compiled = builder(with_obstacles=True, params=p)
    expected = mjx.put_model(compiled)
    for field in ("geom_size", "geom_pos", "body_mass", "body_inertia"):
        got, want = np.asarray(getattr(applied, field)), np.asarray(getattr(expected, field))
        if field == "geom_size":  # a mesh geom's size is unused: its vertices are compared below
            rows = [index.target_geom, *index.obstacle_box_geoms]
        elif field == "geom_pos":
            rows = list(index.object_geoms)
        else:
            rows = [index.target_body, *index.obstacle_bodies]
        np.testing.assert_allclose(got[rows], want[rows], rtol=1e-5, atol=1e-7, err_msg=field)
    mesh = index.obstacle_meshes[0]
    np.testing.assert_allclose(
        np.sort(np.asarray(applied._impl.mesh_convex[mesh].vert), axis=0),
        np.sort(np.asarray(expected._impl.mesh_convex[mesh].vert), axis=0),
        atol=1e-6,
    )
    assert float(applied.geom_friction[index.target_geom, 0]) == pytest.approx(0.8)
    # The slot's box is parked, its cylinder in place; the other slot the other way round.
    assert float(applied.geom_pos[index.obstacle_box_geoms[0], 2]) == model_lib.park_height(0)
    assert float(applied.geom_pos[index.obstacle_cylinder_geoms[0], 2]) == 0.0
    assert float(applied.geom_pos[index.obstacle_cylinder_geoms[1], 2]) == model_lib.park_height(1)
