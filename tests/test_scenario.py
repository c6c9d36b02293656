from common.classifier import ObjectClass
from master.scenario import PAPER_OBJECT_WIDTHS_M, GraspRecord, paper_scenario
from slave.sim.plant import default_plant


def test_the_scenarios_fallback_widths_are_the_default_plants():
    widths = {name: round(obj.width_m, 3) for name, obj in default_plant().objects().items()}
    assert PAPER_OBJECT_WIDTHS_M == widths


def test_scenario_phases_in_the_papers_order():
    phases = []
    for step in paper_scenario():
        if not phases or phases[-1] != step.gesture.phase:
            phases.append(step.gesture.phase)
    assert phases == ["A", "B", "C1", "C2", "C3", "C4", "D"]


def test_grasp_record_keeps_the_felt_grasp():
    rec = GraspRecord(0.17)
    args = dict(d_star_m=0.3, f_s_star_n=1000.0, d_m=0.299, D=0.39, f_s_n=4000.0)
    rec.add("C1", 1.0, 0.05, 1, ObjectClass.UNDETERMINED, **args)
    rec.add("C1", 1.01, 0.9, 1, ObjectClass.HARD, **args)  # felt
    rec.add("C1", 2.0, 0.0, 1, ObjectClass.NONE, **args)  # released
    rec.add("C1", 2.5, 0.2, 1, ObjectClass.UNDETERMINED, **args)  # a later brush while opening
    s = rec.summary()
    assert s["concrete"]["class"] == "hard" and s["concrete"]["felt_at"]["t_s"] == 1.01
    assert s["tyre"] == {"felt_at": None, "peak": None, "k_tm": 1, "class": "none"}


def test_a_felt_reaction_that_ends_undetermined_is_not_the_objects_grasp():
    from common.classifier import ObjectClass
    from master.scenario import GraspRecord

    rec = GraspRecord(0.17)
    # a free-motion reaction on the approach: felt (T_s step), over before it is classified
    rec.add("C3", 27.0, 0.17, 1, ObjectClass.UNDETERMINED, 0.45, 2600.0, 0.445, 0.6, 2603.0)
    rec.add("C3", 27.2, 0.0, 1, ObjectClass.NONE, 0.41, 2618.0, 0.41, 0.55, 2618.0)
    # the foam itself: felt, then found soft
    rec.add("C3", 27.9, 0.17, 1, ObjectClass.UNDETERMINED, 0.3220, 1890.0, 0.3215, 0.42, 1892.0)
    rec.add("C3", 28.1, 0.21, 4, ObjectClass.SOFT, 0.3220, 1890.0, 0.30, 0.40, 2380.0)
    rec.add("C3", 29.8, 0.0, 1, ObjectClass.NONE, 0.31, -2110.0, 0.31, 0.41, -2110.0)
    foam = rec.summary()["foam"]
    assert foam["k_tm"] == 4 and foam["class"] == "soft" and foam["felt_at"]["t_s"] == 27.9
