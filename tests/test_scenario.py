from master.classifier import ObjectClass
from master.scenario import PAPER_OBJECT_WIDTHS_M, GraspRecord, paper_scenario
from slave.sim.objects import paper_objects


def test_the_operator_knows_the_simulated_objects_sizes():
    assert PAPER_OBJECT_WIDTHS_M == {name: obj.width_m for name, obj in paper_objects().items()}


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
    assert s["tyre"] == {"felt_at": None, "k_tm": 1, "class": "none"}
