# %% [markdown]
# # A campaign from Python: run, load, plot
#
# Cells in the `# %%` format (VS Code, Jupyter with jupytext, Spyder); as a script:
# `python examples/campaign_notebook.py`. It runs a small campaign, loads its results as typed
# tables and draws the detection delay and the false-alarm rate with matplotlib.

# %%
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no screen needed; drop this line in a notebook
import matplotlib.pyplot as plt

import fddbench

out = Path("results/notebook-example")
res = fddbench.run_campaign(
    ["ekf", "aekf", "innovation-cusum"],
    ["addsafe-disconnection", "addsafe-nominal"],
    runs=20,
    seed=1,
    out=out,
    force=True,
    progress=True,
)
print(res.summary[["scenario", "contender", "detection_rate", "false_alarm_rate", "delay_median_s"]])

# %% Load it again, as a later session would: the same typed tables.
results = fddbench.load_results(out)
runs = results.runs
print(runs.dtypes[["detected", "detection_delay_s", "false_alarm_episodes"]])

# %% Detection delay per contender on the fault scenario, and the false-alarm rate with its interval.
fault = runs[(runs["scenario"] == "addsafe-disconnection") & runs["detected"].fillna(False)]
names = list(results.summary["contender"].unique())
fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
delays = [fault.loc[fault["contender"] == n, "detection_delay_s"].dropna() for n in names]
a1.boxplot(delays, tick_labels=names)
a1.set_ylabel("detection delay [s]")
a1.set_title("addsafe-disconnection: delay of the detected runs")
s = results.summary[results.summary["scenario"] == "addsafe-nominal"].set_index("contender").loc[names]
rate = s["false_alarm_rate"].to_numpy(float)
err = [rate - s["false_alarm_rate_lo"].to_numpy(float), s["false_alarm_rate_hi"].to_numpy(float) - rate]
a2.errorbar(range(len(names)), rate, yerr=err, fmt="o", capsize=4)
a2.set_xticks(range(len(names)), names)
a2.set_ylim(-0.02, 1.02)
a2.set_ylabel("share of fault-free runs with a false alarm")
a2.set_title("addsafe-nominal: false-alarm rate, Wilson 95 %")
fig.tight_layout()
fig.savefig(out / "notebook.png", dpi=110)
print(f"wrote {out / 'notebook.png'}")
