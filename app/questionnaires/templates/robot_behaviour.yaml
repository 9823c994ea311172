# How the participant saw the blue robot in the races just driven: four 7-point items.
questionnaires:
  - id: robot_behaviour
    title: What was the blue robot like?
    intro: Think of the blue robot in the races you just drove.
    when: after_block
    items:
      - id: aggressive
        kind: likert
        text: The blue robot drove aggressively.
        points: 7
        anchors: [Strongly disagree, Strongly agree]
      - id: predictable
        kind: likert
        text: I could predict what the blue robot would do.
        points: 7
        anchors: [Strongly disagree, Strongly agree]
      - id: fair
        kind: likert
        text: The blue robot raced fairly.
        points: 7
        anchors: [Strongly disagree, Strongly agree]
      - id: hard_to_pass
        kind: likert
        text: How hard was it to get past the blue robot?
        points: 7
        anchors: [Very easy, Very hard]
