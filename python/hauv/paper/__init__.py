"""The paper's own study: its claims (`claims`) and `reproduce`, which reruns its Section IV,
writes the figures and sets each result beside what the paper reports."""
