"""The skills a run found, as a library to keep and replay.

``run_skills(RUN)`` lists them; ``export_skills(RUN, DIR)`` writes a portable library; ``load(
SKILL_DIR)`` gives a skill's card and a policy callable (refusing mismatched versions or task).
"""

from evorew.skills.catalog import SkillError, format_skills, run_skills
from evorew.skills.export import ExportReport, export_skills
from evorew.skills.play import Skill, SkillMismatchWarning, load

__all__ = [
    "ExportReport",
    "Skill",
    "SkillError",
    "SkillMismatchWarning",
    "export_skills",
    "format_skills",
    "load",
    "run_skills",
]
