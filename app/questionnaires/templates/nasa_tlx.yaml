# Raw NASA-TLX (Hart & Staveland 1988; Hart 2006): six 0-100 scales in steps of 5, no pairwise
# weighting. The raw TLX score is the unweighted mean of the six. Every scale runs from low to
# high, and so does performance: 0 is "Perfect", 100 "Failure" (higher is worse on all six).
questionnaires:
  - id: nasa_tlx
    title: How demanding was it?
    intro: Think of the races you just drove. Set each scale to where you think you were.
    when: after_block
    items:
      - id: mental
        kind: slider
        text: How mentally demanding was the task?
        anchors: [Very low, Very high]
        step: 5
      - id: physical
        kind: slider
        text: How physically demanding was the task?
        anchors: [Very low, Very high]
        step: 5
      - id: temporal
        kind: slider
        text: How hurried or rushed was the pace of the task?
        anchors: [Very low, Very high]
        step: 5
      - id: performance
        kind: slider
        text: How successful were you in accomplishing what you were asked to do?
        anchors: [Perfect, Failure]
        step: 5
      - id: effort
        kind: slider
        text: How hard did you have to work to accomplish your level of performance?
        anchors: [Very low, Very high]
        step: 5
      - id: frustration
        kind: slider
        text: How insecure, discouraged, irritated, stressed, and annoyed were you?
        anchors: [Very low, Very high]
        step: 5
    scores:
      - id: raw_tlx
        label: Raw TLX (unweighted mean of the six scales)
        mean_of: [mental, physical, temporal, performance, effort, frustration]
