"""The crossing kind's plan counts both fibres: its balls, its work, its wall time and its memory."""
import pytest

from conftest import scenario
from taichi_fibre import loading, specimen
from taichi_fibre.errors import ScenarioError


def crossing(length="3 mm"):
    return scenario(fibre={"length": length}, ball={"friction": 0.5},
                    test={"kind": "crossing", "crossing_angle_deg": 60.0, "normal_load": "2e-5 N"})


def test_the_plan_counts_fibre_b():
    scn = crossing()
    n = specimen.ball_count(scn.fibre.length, scn.fibre.diameter)
    spec, _, plan = loading.prepare(scn)
    assert spec.n_balls == 2 * n == plan.n_balls
    assert plan.ball_steps == 2 * n * plan.expected_steps
    assert plan.estimated_wall_time_s == pytest.approx(plan.ball_steps / loading.BALL_STEPS_PER_SECOND, rel=1e-12)
    assert loading.check_size(scn, "<test>") == 2 * n


def test_a_plan_derived_without_laying_out_counts_both_fibres_too():
    """``fibre show`` past SECTION_ABOVE_BALLS derives the plan from a section: the same balls, and the
    work counted on them (its steps come from the section's fibre B, lighter than the whole one)."""
    scn = crossing()
    built = loading.prepare(scn)[2]
    derived = loading.prepare(scn, build=False)[2]
    assert derived.n_balls == built.n_balls
    assert derived.derived_from_section and derived.ball_steps == derived.n_balls * derived.expected_steps


def test_the_memory_check_counts_fibre_b(monkeypatch):
    """A crossing whose fibre A alone would fit but A and B together do not is refused."""
    scn = crossing()
    n = specimen.ball_count(scn.fibre.length, scn.fibre.diameter)
    monkeypatch.setattr(loading, "memory_limit_bytes", lambda: int(1.5 * n * loading.BYTES_PER_BALL))
    with pytest.raises(ScenarioError, match=f"fibre.length: {2 * n} balls would need"):
        loading.prepare(scn)
    tensile = scenario(fibre={"length": "3 mm"})
    loading.prepare(tensile)  # the same fibre alone fits


def test_fibres_of_two_balls_are_refused():
    scn = crossing(length="0.5 mm")  # floor(0.5 / 0.34) + 1 = 2 balls a fibre
    with pytest.raises(ScenarioError, match="fibre.length: a crossing test needs fibres of at least three balls"):
        loading.prepare(scn)


@pytest.mark.parametrize("over, field, words", [
    ({"test": {"slide_distance": "1e-9 m"}}, "test.slide_distance", "before it slides"),
    ({"test": {"normal_load": "1e-12 N"}}, "test.normal_load", "too little for the balls' positions"),
])
def test_a_crossing_that_cannot_measure_friction_is_refused_in_one_line(over, field, words):
    """A slide shorter than B's elastic
    travel before it slides (it would report a friction coefficient below mu) and a load too
    small for the positions to resolve: refused before running, naming the field."""
    test = {"kind": "crossing", "crossing_angle_deg": 60.0, "normal_load": "2e-5 N", **over.get("test", {})}
    scn = scenario(fibre={"length": "3 mm"}, ball=over.get("ball", {"friction": 0.5}), test=test)
    with pytest.raises(ScenarioError) as err:
        loading.prepare(scn, "x.yaml")
    assert err.value.field == field and words in str(err.value) and str(err.value).startswith("x.yaml: ")


def test_a_contact_stiff_in_shear_gets_the_step_of_the_two_fibres_in_contact():
    """ks = 1000 kn (ball.stiffness_ratio 0.001): the step is the critical one of A and B in contact,
    counting their contact (it used to be A's alone, refused above B's)."""
    scn = scenario(fibre={"length": "3 mm"}, ball={"friction": 0.5, "stiffness_ratio": 0.001},
                   test={"kind": "crossing", "crossing_angle_deg": 60.0, "normal_load": "2e-5 N"})
    spec, _, plan = loading.prepare(scn, "x.yaml", refuse=False)
    whole = specimen.critical_timestep(spec, scn.solver.damping, contacts=True)
    assert plan.critical_timestep_from == "bonds and contacts"
    assert plan.critical_timestep_s == whole
    assert plan.timestep_s == scn.solver.timestep_safety * whole
    alone = specimen.critical_timestep(specimen.build_chain(scn), scn.solver.damping, contacts=True)
    assert whole < 0.9 * alone
