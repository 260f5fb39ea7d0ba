"""The task catalogue: all 32 EvoGym task ids -> TaskSpec (docs/evogym-physics.md §9).

Difficulty follows the AIEA paper's Tables I-III (11 easy, 11 medium, 9 hard; Traverser-v0,
which the paper leaves out, is hard), which sets the default budget of real evaluations.
"""

from __future__ import annotations

import math

from ..body import VOXEL_SIZE
from . import rewards as R
from . import special as S
from .spec import TaskSpec

FLOOR = ("vel_com", "ort", "rel_pos", "floor:5")
PACKAGE = ("vel_com", "obj_rel_com", "obj_vel", "rel_pos")
BEAM = ("obj_rel_com", "vel_com", "obj_vel", "obj_ort", "rel_pos")
ORT = frozenset({"ort"})
POINTS = frozenset({"points"})
FLIP_STRICT = (math.pi / 2, 3 * math.pi / 2)
PLATFORMS7 = tuple(f"platform_{i}" for i in range(1, 8))
PLATFORMS5 = tuple(f"platform_{i}" for i in range(1, 6))

_TASKS = [
    # ---------------------------------------------------------------- walking (walk.py, multi_goal.py)
    TaskSpec("Walker-v0", "Walker-v0.json", (1, 1), 500, "easy", ("vel_com", "rel_pos"), R.walk_to(99),
             evogym_class="WalkingFlat"),
    TaskSpec("BridgeWalker-v0", "BridgeWalker-v0.json", (2, 5), 500, "easy", ("vel_com", "ort", "rel_pos"),
             R.walk_to(60), evogym_class="SoftBridge"),
    TaskSpec("CaveCrawler-v0", "CaveCrawler-v0.json", (1, 2), 1000, "medium",
             ("vel_com", "rel_pos", "floor:5", "ceil:5"), R.walk_to(69), terrain=("terrain",), evogym_class="Duck"),
    TaskSpec("BidirectionalWalker-v0", "BidirectionalWalker-v0.json", (33, 1), 1000, "medium",
             ("vel_com", "rel_pos", "goal"), S.biwalk_reward, evogym_class="BiWalk",
             init_state=S.biwalk_state, on_reset=S.biwalk_reset, obs_state=S.biwalk_obs,
             quirks="goals are drawn with random.randrange(20, 50) at reset; the observation shows the goal "
                    "current before this step's reward update"),
    # ---------------------------------------------------------------- jumping, flipping, balancing
    TaskSpec("Jumper-v0", "Jumper-v0.json", (32, 1), 500, "easy", ("vel_com", "rel_pos", "floor:2"), R.jump,
             terrain=("ground",), evogym_class="StationaryJump"),
    TaskSpec("Flipper-v0", "Flipper-v0.json", (60, 1), 600, "easy", ("ort", "rel_pos"), R.flip, uses=ORT,
             init_state=S.flip_state, on_reset=S.flip_reset, evogym_class="Flipping",
             quirks="episode ends (no bonus) when the robot's com x < 0.1"),
    TaskSpec("Balancer-v0", "Balancer-v0.json", (15, 3), 600, "easy", ("ort", "rel_pos"),
             R.balance(17 * VOXEL_SIZE, 5.0 * VOXEL_SIZE), evogym_class="Balance",
             quirks="observation is orientation + rel_pos only (an unused helper computes target offsets)"),
    TaskSpec("Balancer-v1", "Balancer-v1.json", (10, 1), 600, "medium", ("ort", "rel_pos"),
             R.balance(17.5 * VOXEL_SIZE, 6 * VOXEL_SIZE), evogym_class="BalanceJump"),
    # ---------------------------------------------------------------- traversing (traverse.py)
    TaskSpec("UpStepper-v0", "UpStepper-v0.json", (1, 1), 600, "medium", FLOOR,
             R.traverse(69, flip_band=(math.pi / 2 - math.pi / 12, 3 * math.pi / 2 + math.pi / 12)), uses=ORT,
             terrain=("ground",), evogym_class="StepsUp"),
    TaskSpec("DownStepper-v0", "DownStepper-v0.json", (1, 11), 500, "easy", FLOOR,
             R.traverse(74, flip_band=FLIP_STRICT), uses=ORT, terrain=("ground",), evogym_class="StepsDown"),
    TaskSpec("ObstacleTraverser-v0", "ObstacleTraverser-v0.json", (2, 1), 1000, "medium", FLOOR,
             R.traverse(79, flip_band=FLIP_STRICT), uses=ORT, terrain=("ground",), evogym_class="WalkingBumpy"),
    TaskSpec("ObstacleTraverser-v1", "ObstacleTraverser-v1.json", (2, 4), 1000, "hard", FLOOR, R.traverse(59),
             terrain=("ground",), evogym_class="WalkingBumpy2"),
    TaskSpec("Hurdler-v0", "Hurdler-v0.json", (2, 4), 1000, "hard", FLOOR, R.traverse(flip_band=FLIP_STRICT),
             uses=ORT, terrain=("ground",), evogym_class="VerticalBarrier"),
    TaskSpec("PlatformJumper-v0", "PlatformJumper-v0.json", (1, 6), 1000, "hard", FLOOR,
             R.traverse(fall_y=0.4, flip_band=FLIP_STRICT), uses=ORT, terrain=PLATFORMS7,
             evogym_class="FloatingPlatform", quirks="falling below y 0.4 costs -3 and ends the episode"),
    TaskSpec("GapJumper-v0", "GapJumper-v0.json", (1, 6), 1000, "hard", FLOOR, R.traverse(fall_y=4 * VOXEL_SIZE),
             terrain=PLATFORMS5, evogym_class="Gaps"),
    TaskSpec("Traverser-v0", "Traverser-v0.json", (1, 9), 600, "hard", FLOOR, R.traverse(59),
             terrain=S.TRAVERSER_TERRAIN, scene=S.traverser_scene, evogym_class="BlockSoup",
             quirks="27 rigid blocks block_0..block_26 added in code; all count as terrain for the floor"),
    # ---------------------------------------------------------------- manipulation (manipulate.py)
    TaskSpec("Lifter-v0", "Lifter-v0.json", (2, 3), 300, "hard", ("vel_com", "obj_rel_com", "obj_vel", "obj_ort",
             "rel_pos"), R.lift, objects=("package",), evogym_class="LiftSmallRect"),
    TaskSpec("Carrier-v0", "Carrier-v0.json", (1, 1), 500, "easy", PACKAGE, R.carry(3.0), objects=("package",),
             evogym_class="CarrySmallRect"),
    TaskSpec("Carrier-v1", "Carrier-v1.json", (1, 4), 1000, "hard", PACKAGE, R.carry_to_table,
             objects=("package",), evogym_class="CarrySmallRectToTable",
             quirks="the package-to-table term is computed and overwritten: reward is robot progress to x 4.0 "
                    "plus the drop penalty (height 0.6, or 0.4 once the package is past x 2.0)"),
    TaskSpec("Pusher-v0", "Pusher-v0.json", (1, 1), 500, "easy", PACKAGE, R.push(99 * VOXEL_SIZE), objects=("package",),
             evogym_class="PushSmallRect"),
    TaskSpec("Pusher-v1", "Pusher-v1.json", (13, 1), 600, "medium", PACKAGE, R.push(69 * VOXEL_SIZE),
             objects=("package",), evogym_class="PushSmallRectOnOppositeSide"),
    TaskSpec("Thrower-v0", "Thrower-v0.json", (1, 1), 300, "medium", PACKAGE, R.throw, objects=("package",),
             evogym_class="ThrowSmallRect", quirks="the motion penalty flips sign when the robot's com x < 0"),
    TaskSpec("Catcher-v0", "Walker-v0.json", (22, 1), 400, "hard",
             ("obj_rel_com", "vel_com", "obj_vel", "obj_ort", "rel_pos"), R.catch, objects=("package",),
             scene=S.catch_scene, scene_variants=S.catch_variants, evogym_class="CatchSmallRect",
             quirks="every reset redraws ox = randint(-6, 4), oy = randint(0, 5) and rebuilds the world"),
    TaskSpec("BeamToppler-v0", "BeamToppler-v0.json", (1, 1), 1000, "easy", BEAM, R.topple, objects=("beam",),
             evogym_class="ToppleBeam"),
    TaskSpec("BeamSlider-v0", "BeamSlider-v0.json", (1, 1), 1000, "hard", BEAM, R.slide, objects=("beam",),
             evogym_class="SlideBeam", quirks="ends with +1 once the beam's com x < 0.2 (as coded)"),
    # ---------------------------------------------------------------- shape change (change_shape.py)
    TaskSpec("AreaMaximizer-v0", "ShapeChange.json", (7, 1), 600, "easy", ("rel_pos",), R.shape_area(1.0),
             uses=POINTS, evogym_class="MaximizeShape"),
    TaskSpec("AreaMinimizer-v0", "ShapeChange.json", (7, 1), 600, "medium", ("rel_pos",), R.shape_area(-1.0),
             uses=POINTS, evogym_class="MinimizeShape"),
    TaskSpec("WingspanMazimizer-v0", "ShapeChange.json", (7, 1), 600, "easy", ("rel_pos",), R.shape_span(0),
             uses=POINTS, evogym_class="MaximizeXShape", quirks="id spelled as EvoGym spells it"),
    TaskSpec("HeightMaximizer-v0", "ShapeChange.json", (7, 1), 500, "medium", ("rel_pos",), R.shape_span(1),
             uses=POINTS, evogym_class="MaximizeYShape"),
    # ---------------------------------------------------------------- climbing (climb.py)
    TaskSpec("Climber-v0", "Climber-v0.json", (1, 1), 400, "medium", ("vel_com", "rel_pos"), R.climb(86),
             evogym_class="Climb0"),
    TaskSpec("Climber-v1", "Climber-v1.json", (1, 1), 600, "medium", ("vel_com", "rel_pos"), R.climb(65),
             evogym_class="Climb1"),
    TaskSpec("Climber-v2", "Climber-v2.json", (1, 1), 1000, "hard", ("vel_com", "ort", "rel_pos", "ceil:3"),
             R.climb(None, x_weight=0.2), terrain=("pipe",), evogym_class="Climb2"),
]

TASKS: dict[str, TaskSpec] = {t.id: t for t in _TASKS}


class UnknownTaskError(KeyError):
    def __str__(self) -> str:
        return self.args[0]


def get_task(task_id: str) -> TaskSpec:
    try:
        return TASKS[task_id]
    except KeyError:
        import difflib

        close = difflib.get_close_matches(str(task_id), list(TASKS), n=1)
        hint = f" (did you mean {close[0]}?)" if close else ""
        raise UnknownTaskError(f"unknown task {task_id!r}{hint}; `aiea tasks` lists all {len(TASKS)}") from None
