"""From the operator's words to tasks, before and during a mission.

- `grammar`: one clause -> a Task (rule-based: "bring me the red cup").
- `plan`: one prompt -> an IntentPlan, its ordered requests with spatial qualifiers.
- `resolve`: each request -> one seen object (names, then meaning, then where it is).
- `semantic`: the sentence-embedding matcher `resolve` falls back on.
- `preflight`: on the ground, whether a prompt needs the task queue and can mean something here.
"""
