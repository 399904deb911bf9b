"""Campaigns: many closed-loop runs (missions x seas x seeds x controllers), serially or on Ray, and their results.

``spec`` reads and checks a campaign file and expands it into runs; ``controllers`` builds every controller a
campaign can compare (the one place to add one); ``metrics`` scores a trajectory; ``run`` is the pure run function
(one run spec -> one result row, in-process or SITL); ``driver`` executes runs serially or as Ray tasks with
resume and progress; ``results`` writes the rows, the summary and the plots; ``cli`` is ``python -m experiments
campaign``.
"""
