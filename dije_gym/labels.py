"""Per-pixel semantic labels of the ground truth (``GroundTruth.labels``)."""

LABEL_BACKGROUND = 0
LABEL_ROBOT = 1
LABEL_TOOL = 2
LABEL_DISTRACTOR = 3

LABEL_NAMES = {
    LABEL_BACKGROUND: "background",
    LABEL_ROBOT: "robot",
    LABEL_TOOL: "tool",
    LABEL_DISTRACTOR: "distractor",
}
