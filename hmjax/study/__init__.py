"""The perceptual study of Sadoughi & Busso (2016), Sec. 5.3: stimuli, rating page, analysis.

::

    hmjax study build --conditions C1,C2,C3-1 --segments 20 --out study/
    hmjax study serve study/ --port 8000 --ratings study/ratings.jsonl --per-rater 10
    hmjax study analyze study/ratings.jsonl --out study/analysis

Modules: :mod:`~hmjax.study.build` (segments of two consecutive turns, head motion per
condition from models trained as the protocol trains them, one video per segment and
condition), :mod:`~hmjax.study.layout` (the study folder: ``manifest.json``, the served
``site/``, opaque video names, the page from ``static/``), :mod:`~hmjax.study.serve`
(the rating page and its JSON API on 127.0.0.1: balanced assignment, server-side checks,
one JSONL line per rating), :mod:`~hmjax.study.analyze` (mean and 95 % CI per condition,
Kruskal-Wallis, Tukey HSD, Dunn's test with Holm or Bonferroni correction, Figure 4).
"""
