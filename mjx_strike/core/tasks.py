"""The two tasks, each with its agent: "lowlevel" strikes a lone target towards a nearby goal;
"global" strikes it across a table with obstacles, penalised for moving them."""

LOWLEVEL = "lowlevel"
GLOBAL = "global"
TASKS = (LOWLEVEL, GLOBAL)
