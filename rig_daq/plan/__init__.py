"""The lab's programme of tests (`rig-daq plan`): a plan of cells (wheel × power × repeat) in the data
folder, each cell's state from its runs, the next test, and the fit when the last cell is done."""

from .cells import ABORTED, DONE, RUNNING, TO_DO, CellState, NextTest, confirm_wheel, next_test, runs_of, states
from .file import Cell, Plan, PlanError, list_plans, load_plan, new_plan, plan_path, publish_plan, report_folder

__all__ = ["ABORTED", "DONE", "RUNNING", "TO_DO", "Cell", "CellState", "NextTest", "Plan", "PlanError",
           "confirm_wheel", "list_plans", "load_plan", "new_plan", "next_test", "plan_path", "publish_plan",
           "report_folder", "runs_of", "states"]
