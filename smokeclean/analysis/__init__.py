"""Analysis of results: quality metrics on labelled clouds (:mod:`.metrics`, :mod:`.evaluation`)
and the paper's obstacle-avoidance evaluation, the APF repulsive force (:mod:`.apf`,
:mod:`.apf_text`)."""
