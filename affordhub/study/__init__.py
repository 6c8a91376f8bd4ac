"""The perceptual study (the paper's Table I) and the "try the model" page.

- `create`: a pairwise study folder: scenes, goals sampled once per question (PNG), a manifest.
- `store`: the answers, in SQLite inside the study folder (one transaction per answer).
- `server`: the FastAPI app that serves the study page, the answer API and the "try the model" page.
- `report`: preference of each model over each other, mean and std over workers, 95% intervals.
"""
